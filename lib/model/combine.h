#pragma once
// Multi-image shape combination (paper Sec. 3.3, Eqn. 4).
//
// Each image n gives a diagonal Gaussian N(μ_n, diag(σ²_n)) over β. Under the
// paper's conditional-independence assumption and an improper uniform prior
// (supplementary, Eqn. 9), the group posterior is their normalised product:
//   S = (Σ_n Σ_n⁻¹)⁻¹,   m = S Σ_n Σ_n⁻¹ μ_n,
// i.e. per-dimension precision weighting. "Mean" is the plain-average baseline.

#include <cstdint>

#include <torch/types.h>

#include "core/options.h"

namespace mshape::model {

struct ShapeGaussian {
  torch::Tensor mean;  // [D]
  torch::Tensor var;   // [D]
};

// means, vars: [N,D] (N >= 1 images of one subject), vars > 0.
// Returns the product of Gaussians. Computed in float64 internally: a near-
// infinite variance input contributes (almost) zero precision and is ignored.
ShapeGaussian combine_product_of_gaussians(const torch::Tensor& means, const torch::Tensor& vars);

// The product with the training prior divided out (beyond the paper). The
// network is trained on β ~ N(0, prior_var·I), so each image's Gaussian is a
// posterior under that prior, not a likelihood: the plain product above counts
// the prior N times, and a direction no view sees (μ_n ≈ 0, σ²_n ≈ prior_var
// for every n) comes out N times too certain. Under the paper's conditional
// independence of the views given β, the exact posterior is
//   p(β | x_1..x_N) ∝ p(β)^(1−N) ∏_n p(β | x_n):
//   Λ = Λ0 + Σ_n (Λ_n − Λ0),   m = Λ⁻¹ Σ_n Λ_n μ_n      (Λ = σ⁻², Λ0 = 1/prior_var),
// with each Λ_n first floored at Λ0 (an image wider than the prior adds no
// precision, and the fused precision stays >= Λ0; its mean still enters the
// sum with weight Λ0). N = 1 gives the image's own Gaussian, its variance
// capped at prior_var. means, vars as above; prior_var > 0 and finite.
// Measured: docs/results.md, "Beyond the paper: the product with the training
// prior divided out".
ShapeGaussian combine_product_with_prior(const torch::Tensor& means, const torch::Tensor& vars,
                                         double prior_var);

// Plain average of the means; var = mean of vars / N (reported by the demo,
// and the spread of the group's β prior in refinement with combine = mean).
ShapeGaussian combine_mean(const torch::Tensor& means, const torch::Tensor& vars);

// The ways a group's shapes are fused (the demo's `combine`, eval's Table-1 methods):
//   pc        the paper's product of Gaussians (Eqn. 4; combine_product_of_gaussians)
//   mean      the plain average of the means (combine_mean)
//   pc_prior  the product with the training prior divided out
//             (combine_product_with_prior): calibrated group spreads, better shape
//             on corrupted groups, worse on clean ones (docs/results.md, "Beyond
//             the paper")
enum class ShapeCombination { kPc, kMean, kPcPrior };
MSHAPE_ENUM_NAMES(ShapeCombination, {ShapeCombination::kPc, "pc"},
                  {ShapeCombination::kMean, "mean"}, {ShapeCombination::kPcPrior, "pc_prior"})
// Words for readers ("probabilistic combination", "mean", "probabilistic
// combination, prior divided out"): the demo's index.html heading.
const char* describe(ShapeCombination how);
// One of the three above; prior_var is read by kPcPrior only.
ShapeGaussian combine_shapes(ShapeCombination how, const torch::Tensor& means,
                             const torch::Tensor& vars, double prior_var);

// Outlier views: is image i's Gaussian consistent with the rest of the group?
// The leave-one-out product L_i = ∏_{n≠i} N(μ_n, Σ_n) (as above)
// has mean m_i and diagonal variance s_i. If every image sees one body,
// μ_i − m_i ~ N(0, Σ_i + diag(s_i)), so the squared Mahalanobis distance
//   χ²_i = Σ_d (μ_id − m_id)² / (σ²_id + s_id)
// is χ²-distributed with D degrees of freedom (D = num_betas). Computed in
// float64. means, vars: [N,D] float32 or float64, N >= 2, vars > 0 and
// finite (an infinite variance would make every statistic 0). Returns [N]
// float64. With N = 2 both values are equal: a pair cannot say which image
// is the odd one.
torch::Tensor leave_one_out_chi2(const torch::Tensor& means, const torch::Tensor& vars);

struct OutlierTest {
  // [N] float64: each image against the product of the other images that
  // were kept (for a flagged image: all kept images); NaN when N = 1.
  torch::Tensor chi2;
  torch::Tensor outlier;      // [N] bool: flagged (to be left out of the fusion)
  bool inconsistent = false;  // a kept image still exceeds the threshold (e.g. N = 2)
  int64_t num_outliers() const;
};

// Flags outliers one per pass: while at least 3 images are kept, the kept
// image with the largest leave-one-out χ² among the kept ones is flagged
// if that value exceeds `threshold`, then the statistics are recomputed
// without it. At most floor((N-1)/2) images are flagged, so the kept images
// are always a majority (a group split in two halves is reported as
// inconsistent, not resolved). N = 1: nothing to test; N = 2: nothing is
// flagged, `inconsistent` says whether the pair disagrees. means, vars as
// leave_one_out_chi2 but N >= 1; threshold > 0.
OutlierTest flag_outliers(const torch::Tensor& means, const torch::Tensor& vars, double threshold);

}  // namespace mshape::model
