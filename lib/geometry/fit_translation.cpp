#include "geometry/fit_translation.h"

#include "core/torch_api.h"

#include <algorithm>

#include "core/error.h"

namespace mshape::geometry {

std::array<double, 3> fit_translation(const float* joints, const float* uv, const uint8_t* use,
                                      int num_joints, double f, double cc, int R) {
  MSHAPE_CHECK(num_joints >= 1 && f > 0 && R >= 1, "fit_translation: need num_joints >= 1, focal > 0 and crop_side >= 1, got ",
               num_joints, ", ", f, ", ", R);
  std::array<double, 3> out{};
  double A[3][3] = {{0}}, bvec[3] = {0};
  int used = 0;
  for (int k = 0; k < num_joints; ++k) {
    if (!use[k]) continue;
    ++used;
    const double X = joints[3 * k], Y = joints[3 * k + 1], Z = joints[3 * k + 2];
    const double du = uv[2 * k] - cc, dv = uv[2 * k + 1] - cc;
    // rows: [f, 0, -du] t = du Z - f X ;  [0, f, -dv] t = dv Z - f Y
    const double r1[3] = {f, 0, -du}, r2[3] = {0, f, -dv};
    const double b1 = du * Z - f * X, b2 = dv * Z - f * Y;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) A[a][b] += r1[a] * r1[b] + r2[a] * r2[b];
      bvec[a] += r1[a] * b1 + r2[a] * b2;
    }
  }
  if (used >= 3) {
    // The tiny ridge keeps the solve defined when the joints are collinear.
    const auto At = torch::from_blob(&A[0][0], {3, 3}, torch::kFloat64).clone();
    const auto bt = torch::from_blob(bvec, {3, 1}, torch::kFloat64).clone();
    const auto t = torch::linalg_solve(At + 1e-9 * torch::eye(3, torch::kFloat64), bt);
    for (int k = 0; k < 3; ++k) out[size_t(k)] = t[k][0].item<double>();
    if (out[2] > 0.1) return out;
  }
  double lo = 1e9, hi = -1e9, mx = 0, my = 0;
  for (int k = 0; k < num_joints; ++k) {
    lo = std::min(lo, double(joints[3 * k + 1]));
    hi = std::max(hi, double(joints[3 * k + 1]));
    mx += joints[3 * k] / double(num_joints);
    my += joints[3 * k + 1] / double(num_joints);
  }
  out[0] = -mx;
  out[1] = -my;
  out[2] = f * std::max(0.5, hi - lo) / (0.8 * R);
  return out;
}

}  // namespace mshape::geometry
