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

// The weak-perspective camera made a pinhole one with the same scale at the
// body's origin: a camera of normalised focal length f and principal point c
// (both in the [−1, 1] frame above), the body at the depth its scale implies
// (t_z = f/s), so that
//   n = c + (s·(xy + t) − c) / max(0.1, 1 + s·z / f).
// It equals the weak-perspective n for z = 0 and for 1/f = 0 (an infinitely
// long focal length). `points_cam` [B,N,3] camera frame (x right, y down,
// z forward, origin at the body's root), metres; `cam` [B,3] (s, tx, ty);
// `inv_focal` [B] 1/f (0: weak perspective); `principal` [B,2] c.
// Returns [B,N,2] normalised image coordinates.
at::Tensor pinhole_from_weak_project(const at::Tensor& points_cam, const at::Tensor& cam,
                                     const at::Tensor& inv_focal, const at::Tensor& principal);
// Camera-frame points [B,N,3] moved in x and y so that their weak-perspective
// projection through `cam` is pinhole_from_weak_project's (z kept): draws a
// pinhole fit with the orthographic pictures and measures of demo/figures.h.
at::Tensor weak_equivalent_points(const at::Tensor& points_cam, const at::Tensor& cam,
                                  const at::Tensor& inv_focal, const at::Tensor& principal);

}  // namespace mshape::geometry
