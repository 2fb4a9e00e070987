#pragma once
// 3D error metrics of the paper and its predecessor STRAPS (REFERENCE.md,
// "Metrics"). Point sets are batched [B,N,3] in metres; errors come back per
// sample ([B]) in metres (multiply by 1000 for the paper's mm).

#include <torch/types.h>

namespace mshape::eval {

// Scale correction (STRAPS): per sample, move `pred` to the target's centroid
// and scale it to the target's RMS radius:
//   P' = (P − mean P) · rms(T)/rms(P) + mean T,  rms(X) = sqrt(Σ‖x − x̄‖²/N).
// pred, target: [B,N,3] -> [B,N,3].
torch::Tensor scale_correct(const torch::Tensor& pred, const torch::Tensor& target);

// Similarity Procrustes alignment of `pred` onto `target` (rotation, uniform
// scale, translation; Umeyama's SVD solution with the reflection fix, so the
// rotation is proper). [B,N,3] -> aligned [B,N,3].
torch::Tensor procrustes_align(const torch::Tensor& pred, const torch::Tensor& target);

// Mean per-point Euclidean distance, [B,N,3] x2 -> [B].
torch::Tensor mean_point_error(const torch::Tensor& pred, const torch::Tensor& target);

// PVE-T-SC / MPJPE-SC: mean error after scale correction. [B].
torch::Tensor error_sc(const torch::Tensor& pred, const torch::Tensor& target);
// PVE-PA / MPJPE-PA: mean error after Procrustes alignment. [B].
torch::Tensor error_pa(const torch::Tensor& pred, const torch::Tensor& target);

// Geodesic distance between rotations (the global-orientation error): per
// element, the angle of M = R_predᵀ·R_target in radians, in [0, π],
//   angle = atan2(‖vee(M − Mᵀ)‖ / 2, (tr M − 1) / 2),
// accurate near 0 and near π (acos of the trace alone is not). Both rotations
// must be in the same frame; a change of frame common to both (R -> F·R, e.g.
// body -> camera) leaves the angle unchanged. pred, target: equal [...,3,3]
// proper rotations (float32/float64) -> [...] (same dtype), radians.
torch::Tensor rotation_geodesic_error(const torch::Tensor& pred, const torch::Tensor& target);

}  // namespace mshape::eval
