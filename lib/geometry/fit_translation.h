#pragma once
// The camera translation that puts a body's 3D joints onto 2D joints under a
// pinhole camera (SPIN's estimate_translation): used to render the
// ground-truth silhouette of a 3DPW sample where the dataset gives only 2D
// joints (pipeline/eval_pw3d.cpp).

#include <array>
#include <cstdint>

namespace mshape::geometry {

// Translation t (camera frame, metres; x right, y down, z forward as the
// renderer uses them) such that the pinhole projection of joints + t,
//   u = f·(X + tx)/(Z + tz) + c,  v = f·(Y + ty)/(Z + tz) + c,
// best matches uv, by linear least squares of
//   f·(X + tx) − (u − c)·(Z + tz) = 0  and likewise for y.
//
//   joints     [num_joints,3] float32, camera-frame orientation, no translation
//   uv         [num_joints,2] float32, pixels of a square crop of side crop_side
//   use        [num_joints] 1 for the joints to fit, 0 to ignore
//   focal      f, pixels;  principal  c, pixels (the same for u and v)
//
// Fewer than 3 joints to fit, or a solution with tz <= 0.1 m (behind or at
// the camera): the body's centre (mean of all joints) on the optical axis at
// the depth where its height (y range of all joints, at least 0.5 m) fills
// 80 % of the crop.
std::array<double, 3> fit_translation(const float* joints, const float* uv, const uint8_t* use,
                                      int num_joints, double focal, double principal,
                                      int crop_side);

}  // namespace mshape::geometry
