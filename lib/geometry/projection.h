#pragma once
// Camera projections of batched 3D points. Differentiable, any floating dtype,
// any device.

#include <ATen/core/Tensor.h>

namespace mshape::geometry {

// Pinhole projection of camera-frame points (x right, y down, z forward, as
// the renderer uses them; z must be > 0):
//   u = fx·x/z + cx,  v = fy·y/z + cy.
// `points_cam` [B,N,3] metres; `focal` [B] or [B,2] (fx, fy) pixels, or a
// 0-dim tensor / [1] shared by the batch; `principal` [B,2] or [2] pixels.
// Returns [B,N,2] pixels.
at::Tensor perspective_project(const at::Tensor& points_cam, const at::Tensor& focal,
                               const at::Tensor& principal);
// Same with one focal length and principal point for the whole batch.
at::Tensor perspective_project(const at::Tensor& points_cam, double focal, double cx, double cy);

// Weak-perspective projection (HierProb3D): uv = s·(xy + t), in normalised
// image coordinates [−1, 1] (pixel targets map as 2j/W − 1).
// `points` [B,N,3]; `cam` [B,3] = (s, tx, ty). Returns [B,N,2].
at::Tensor weak_perspective_project(const at::Tensor& points, const at::Tensor& cam);

}  // namespace mshape::geometry
