#include "testing/random_model.h"

#include "core/torch_api.h"

#include "core/error.h"

namespace mshape::body {

BodyModelData random_body_model(const RandomBodyModelOptions& o) {
  MSHAPE_CHECK(o.num_vertices >= 3 && o.num_faces >= 0 && o.num_betas > 0,
               "random_body_model: invalid sizes V=", o.num_vertices, " F=", o.num_faces,
               " NB=", o.num_betas);
  auto gen = at::detail::createCPUGenerator(o.seed);
  const auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  const int64_t v = o.num_vertices;
  BodyModelData d;
  d.source = "random body model (V=" + std::to_string(v) + ", seed " + std::to_string(o.seed) + ")";
  d.v_template = torch::randn({v, 3}, gen, f64) * 0.3;
  d.shapedirs = torch::randn({v, 3, o.num_betas}, gen, f64) * 0.01;
  d.posedirs = o.pose_blendshapes ? torch::randn({v, 3, kNumPoseBlend}, gen, f64) * 0.001
                                  : torch::zeros({v, 3, kNumPoseBlend}, f64);
  auto w = torch::randn({v, kNumJoints}, gen, f64).abs();
  d.weights = w / w.sum(1, true);
  auto jr = torch::randn({kNumJoints, v}, gen, f64).abs();
  d.J_regressor = jr / jr.sum(1, true);
  d.parents = torch::tensor(std::vector<int64_t>(kSmplParents.begin(), kSmplParents.end()));
  d.faces = torch::randint(0, v, {o.num_faces, 3}, gen, torch::kInt64);
  return d;
}

}  // namespace mshape::body
