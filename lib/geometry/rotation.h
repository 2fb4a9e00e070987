#pragma once
// Batched rotation representations: axis-angle <-> matrix, 6D <-> matrix.
//
// All functions take and return tensors of any floating dtype (float32,
// float64) on any device, support an arbitrary number of leading batch
// dimensions written `...`, and are differentiable with torch autograd.
// Matrices act on column vectors (x' = R x), as in SMPL.

#include <ATen/core/Tensor.h>

namespace mshape::geometry {

// Rodrigues' formula, exact: `axis_angle` [...,3] (direction = axis, norm =
// angle in radians) -> [...,3,3] proper rotation, orthonormal to rounding.
// R = I + (sin a / a)·K + ((1 − cos a)/a²)·K², K = [θ]×, with Taylor series
// below a = 1e-3 so values and gradients are exact at and near 0.
at::Tensor axis_angle_to_matrix(const at::Tensor& axis_angle);

// Rodrigues in the smplx convention (batch_rodrigues; REFERENCE.md):
// angle = |θ + 1e-8|, axis = θ / angle. Used by the body layer for parity with
// the reference implementation. The offset makes R(0) = I exactly but leaves
// R off orthonormality by ~1e-8·|θ|/angle elsewhere (R differs from the
// exact one by < 1e-7).
at::Tensor axis_angle_to_matrix_smplx(const at::Tensor& axis_angle);

// Inverse of Rodrigues: `rotation` [...,3,3] (proper rotation) -> [...,3]
// with angle in [0, π]. Accurate near 0 (Taylor series of angle/sin) and near
// π (axis from the symmetric part (R + Rᵀ)/2 − cos·I = (1 − cos)·n nᵀ, sign
// from the antisymmetric part). At exactly π the sign of the axis is
// arbitrary (both are the same rotation). Differentiable away from angle = π.
at::Tensor matrix_to_axis_angle(const at::Tensor& rotation);

// 6D representation of Zhou et al. (CVPR 2019), HierProb3D/SPIN layout:
// `rot6d` [...,6] read as a [3,2] matrix (row-major) whose two columns a1, a2
// are orthonormalised by Gram-Schmidt: b1 = a1/|a1|,
// b2 = normalise(a2 − (b1·a2) b1), b3 = b1 × b2; returns [b1 b2 b3] as the
// columns of [...,3,3]. Inputs with |a1| = 0 or a2 ∥ a1 are degenerate.
at::Tensor rot6d_to_matrix(const at::Tensor& rot6d);

// The first two columns of `rotation` [...,3,3] in the same layout -> [...,6].
// rot6d_to_matrix(matrix_to_rot6d(R)) == R for rotations.
at::Tensor matrix_to_rot6d(const at::Tensor& rotation);

// The chordal L2 mean of rotations `rotations` [B,K,3,3] over K: the proper
// rotation nearest (Frobenius) to their arithmetic mean, U·diag(1,1,det)·Vᵀ
// from its SVD -> [B,3,3]. For two rotations it is their geodesic midpoint;
// for K rotations within a few tens of degrees of each other it is within a
// fraction of a degree of the geodesic (Karcher) mean. Ill-defined when the
// arithmetic mean is rank-deficient (e.g. two rotations a half turn apart).
at::Tensor rotation_mean(const at::Tensor& rotations);

}  // namespace mshape::geometry
