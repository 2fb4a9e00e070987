#include "geometry/projection.h"

#include "core/torch_api.h"

namespace mshape::geometry {

namespace {
void check_points(const at::Tensor& p, const char* fn) {
  TORCH_CHECK(p.dim() == 3 && p.size(2) == 3, fn, ": argument 'points' must be [B,N,3], got ",
              p.sizes());
  TORCH_CHECK(p.is_floating_point(), fn, ": argument 'points' must be floating point");
}
}  // namespace

at::Tensor perspective_project(const at::Tensor& points_cam, const at::Tensor& focal,
                               const at::Tensor& principal) {
  check_points(points_cam, "perspective_project");
  const int64_t b = points_cam.size(0);
  // Normalise focal to [B or 1, 1, 2] and principal to [B or 1, 1, 2].
  at::Tensor f;
  if (focal.dim() == 0 || (focal.dim() == 1 && focal.size(0) == 1)) {
    f = focal.reshape({1, 1, 1}).expand({1, 1, 2});
  } else if (focal.dim() == 1 && focal.size(0) == b) {
    f = focal.reshape({b, 1, 1}).expand({b, 1, 2});
  } else if (focal.dim() == 2 && focal.size(0) == b && focal.size(1) == 2) {
    f = focal.unsqueeze(1);
  } else {
    TORCH_CHECK(false,
                "perspective_project: argument 'focal' must be [], [1], [B] or [B,2] with B=", b,
                ", got ", focal.sizes());
  }
  at::Tensor c;
  if (principal.dim() == 1 && principal.size(0) == 2) {
    c = principal.reshape({1, 1, 2});
  } else if (principal.dim() == 2 && principal.size(0) == b && principal.size(1) == 2) {
    c = principal.unsqueeze(1);
  } else {
    TORCH_CHECK(false, "perspective_project: argument 'principal' must be [2] or [B,2] with B=", b,
                ", got ", principal.sizes());
  }
  auto xy = points_cam.narrow(2, 0, 2);
  auto z = points_cam.narrow(2, 2, 1);
  return xy / z * f.to(points_cam.dtype()) + c.to(points_cam.dtype());
}

at::Tensor perspective_project(const at::Tensor& points_cam, double focal, double cx, double cy) {
  check_points(points_cam, "perspective_project");
  auto xy = points_cam.narrow(2, 0, 2);
  auto z = points_cam.narrow(2, 2, 1);
  auto c = torch::tensor({cx, cy}, points_cam.options());
  return xy / z * focal + c;
}

at::Tensor weak_perspective_project(const at::Tensor& points, const at::Tensor& cam) {
  check_points(points, "weak_perspective_project");
  TORCH_CHECK(cam.dim() == 2 && cam.size(0) == points.size(0) && cam.size(1) == 3,
              "weak_perspective_project: argument 'cam' must be [B,3] = (s, tx, ty) with B=",
              points.size(0), ", got ", cam.sizes());
  auto s = cam.narrow(1, 0, 1).unsqueeze(1);  // [B,1,1]
  auto t = cam.narrow(1, 1, 2).unsqueeze(1);  // [B,1,2]
  return s * (points.narrow(2, 0, 2) + t);
}

at::Tensor pinhole_from_weak_project(const at::Tensor& points_cam, const at::Tensor& cam,
                                     const at::Tensor& inv_focal, const at::Tensor& principal) {
  const int64_t b = points_cam.size(0);
  TORCH_CHECK(inv_focal.dim() == 1 && inv_focal.size(0) == b,
              "pinhole_from_weak_project: argument 'inv_focal' must be [B] with B=", b, ", got ",
              inv_focal.sizes());
  TORCH_CHECK(principal.dim() == 2 && principal.size(0) == b && principal.size(1) == 2,
              "pinhole_from_weak_project: argument 'principal' must be [B,2] with B=", b,
              ", got ", principal.sizes());
  const auto n_weak = weak_perspective_project(points_cam, cam);  // [B,N,2]
  const auto c = principal.unsqueeze(1);                          // [B,1,2]
  const auto s = cam.narrow(1, 0, 1).unsqueeze(1);                // [B,1,1]
  // The perspective divide relative to the root's depth f/s (clamped so a
  // point at or behind the camera cannot flip or explode).
  const auto k = (1 + s * points_cam.narrow(2, 2, 1) * inv_focal.view({b, 1, 1})).clamp_min(0.1);
  return c + (n_weak - c) / k;
}

at::Tensor weak_equivalent_points(const at::Tensor& points_cam, const at::Tensor& cam,
                                  const at::Tensor& inv_focal, const at::Tensor& principal) {
  const auto n = pinhole_from_weak_project(points_cam, cam, inv_focal, principal);
  const auto s = cam.narrow(1, 0, 1).unsqueeze(1);
  const auto t = cam.narrow(1, 1, 2).unsqueeze(1);
  return at::cat({n / s - t, points_cam.narrow(2, 2, 1)}, 2);
}

}  // namespace mshape::geometry
