#pragma once
// Multi-image shape combination (paper Sec. 3.3, Eqn. 4).
//
// Each image n gives a diagonal Gaussian N(μ_n, diag(σ²_n)) over β. Under the
// paper's conditional-independence assumption and an improper uniform prior
// (supplementary, Eqn. 9), the group posterior is their normalised product:
//   S = (Σ_n Σ_n⁻¹)⁻¹,   m = S Σ_n Σ_n⁻¹ μ_n,
// i.e. per-dimension precision weighting. "Mean" is the plain-average baseline.

#include <torch/types.h>

namespace mshape::model {

struct ShapeGaussian {
  torch::Tensor mean;  // [D]
  torch::Tensor var;   // [D]
};

// means, vars: [N,D] (N >= 1 images of one subject), vars > 0.
// Returns the product of Gaussians. Computed in float64 internally: a near-
// infinite variance input contributes (almost) zero precision and is ignored.
ShapeGaussian combine_product_of_gaussians(const torch::Tensor& means, const torch::Tensor& vars);

// Plain average of the means; var = mean of vars / N (reported, not used).
ShapeGaussian combine_mean(const torch::Tensor& means, const torch::Tensor& vars);

}  // namespace mshape::model
