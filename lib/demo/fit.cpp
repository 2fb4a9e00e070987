#include "demo/fit.h"

#include "core/torch_api.h"

#include <cmath>
#include <limits>

#include "demo/figures.h"
#include "geometry/projection.h"

namespace mshape::demo {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

FitMeasure fit_measure(const at::Tensor& coco, const at::Tensor& vertices, const at::Tensor& faces,
                       const at::Tensor& cam, const encoding::Proxy& proxy) {
  const int R = proxy.resolution;
  TORCH_CHECK(R > 0 && proxy.data.size() >= size_t(R) * R, "fit_measure: malformed proxy");
  TORCH_CHECK(vertices.dim() == 2 && vertices.size(1) == 3 &&
                  vertices.scalar_type() == torch::kFloat32 && vertices.device().is_cpu(),
              "fit_measure: vertices must be [V,3] float32 on the CPU");
  TORCH_CHECK(faces.dim() == 2 && faces.size(1) == 3 && faces.scalar_type() == torch::kInt32 &&
                  faces.device().is_cpu(),
              "fit_measure: faces must be [F,3] int32 on the CPU");
  TORCH_CHECK(cam.dim() == 1 && cam.size(0) == 3 && cam.scalar_type() == torch::kFloat32 &&
                  cam.device().is_cpu(),
              "fit_measure: cam must be [3] float32 (s, tx, ty) on the CPU");
  TORCH_CHECK(!coco.defined() || (coco.dim() == 2 && coco.size(0) == 17 && coco.size(1) == 3 &&
                                  coco.scalar_type() == torch::kFloat32 && coco.device().is_cpu()),
              "fit_measure: coco_joints must be [17,3] float32 on the CPU");
  const auto c = cam.contiguous();
  const float camv[3] = {c[0].item<float>(), c[1].item<float>(), c[2].item<float>()};
  TORCH_CHECK(std::isfinite(camv[0]) && camv[0] > 0, "fit_measure: camera scale must be > 0, got ",
              camv[0]);
  FitMeasure f;

  // Joints: the training's 2D projection (pipeline/objective.cpp), so the
  // figure is the distance the 2D loss sees, in crop pixels / R.
  f.joint_distance = kNaN;
  if (coco.defined()) {
    const auto flip = torch::tensor({1.f, -1.f, -1.f});
    const auto n = geometry::weak_perspective_project((coco * flip).unsqueeze(0), c.unsqueeze(0))[0]
                       .contiguous();  // [17,2] normalised crop coordinates
    const float* np = n.data_ptr<float>();
    double sum = 0;
    for (int k = 0; k < 17; ++k) {
      if (!proxy.visible[size_t(k)]) continue;
      const double du = (np[2 * k] + 1) * 0.5 * R - proxy.joints[size_t(2 * k)];
      const double dv = (np[2 * k + 1] + 1) * 0.5 * R - proxy.joints[size_t(2 * k + 1)];
      sum += std::hypot(du, dv);
      ++f.joint_count;
    }
    if (f.joint_count > 0) f.joint_distance = sum / f.joint_count / R;
  }

  // Silhouette: the overlay's view with the identity crop is the crop frame.
  encoding::CropTransform identity;
  identity.resolution = R;
  const auto view = weak_perspective_view(camv, identity, 1.0, R, R);
  const auto vb = vertices.contiguous();
  const auto fc = faces.contiguous();
  const auto vc = camera_from_body(vb.data_ptr<float>(), vb.size(0));
  const cv::Mat cover = render_coverage(view, vc.data(), vb.size(0), fc.data_ptr<int32_t>(),
                                        fc.size(0));
  const uint8_t* m = cover.ptr<uint8_t>();
  int64_t inter = 0, uni = 0;
  for (int64_t i = 0; i < int64_t(R) * R; ++i) {
    const bool a = m[i] != 0, b = proxy.data[size_t(i)] > 0.5f;
    inter += a && b;
    uni += a || b;
  }
  f.silhouette_iou = uni > 0 ? double(inter) / double(uni) : kNaN;
  return f;
}

FitMeasure mean_fit(const std::vector<FitMeasure>& fits) {
  FitMeasure g;
  double sd = 0, si = 0;
  int nd = 0, ni = 0;
  for (const auto& f : fits) {
    g.joint_count += f.joint_count;
    if (std::isfinite(f.joint_distance)) sd += f.joint_distance, ++nd;
    if (std::isfinite(f.silhouette_iou)) si += f.silhouette_iou, ++ni;
  }
  g.joint_distance = nd > 0 ? sd / nd : kNaN;
  g.silhouette_iou = ni > 0 ? si / ni : kNaN;
  return g;
}

}  // namespace mshape::demo
