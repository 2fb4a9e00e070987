#include "pipeline/distribution_predictor.h"

#include "core/torch_api.h"

#include <algorithm>
#include <vector>

namespace mshape::pipeline {

at::Tensor DistributionPredictor::tpose_vertices(const at::Tensor& betas) {
  TORCH_CHECK(betas.dim() == 2, "tpose_vertices: betas must be [N,NB], got ", betas.sizes());
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> out;
  const int64_t n = betas.size(0), step = std::max(1, vertex_batch());
  for (int64_t i = 0; i < n; i += step) {
    const auto b = betas.slice(0, i, std::min(n, i + step)).to(device(), torch::kFloat);
    out.push_back(body()->tpose(b).vertices.to(torch::kCPU));
  }
  return torch::cat(out, 0);
}

at::Tensor DistributionPredictor::posed_vertices(const at::Tensor& betas,
                                                 const at::Tensor& body_pose,
                                                 const at::Tensor& global_orient) {
  TORCH_CHECK(betas.dim() == 2 && body_pose.dim() == 2 && global_orient.dim() == 2 &&
                  betas.size(0) == body_pose.size(0) && betas.size(0) == global_orient.size(0),
              "posed_vertices: expected [N,NB], [N,69], [N,3], got ", betas.sizes(), ", ",
              body_pose.sizes(), ", ", global_orient.sizes());
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> out;
  const int64_t n = betas.size(0), step = std::max(1, vertex_batch());
  for (int64_t i = 0; i < n; i += step) {
    const int64_t e = std::min(n, i + step);
    auto to = [&](const at::Tensor& t) { return t.slice(0, i, e).to(device(), torch::kFloat); };
    out.push_back(
        body()->forward(to(betas), to(body_pose), to(global_orient)).vertices.to(torch::kCPU));
  }
  return torch::cat(out, 0);
}

}  // namespace mshape::pipeline
