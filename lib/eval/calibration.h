#pragma once
// Calibration of predicted diagonal Gaussians (beyond the paper): how often
// the true value falls inside the predicted central interval μ ± k·σ, against
// the probability such an interval should hold under the prediction itself.
// A calibrated predictor has observed = expected at every level (68.27 % at
// k = 1, 95.45 % at k = 2); observed < expected means over-confident σ.

#include <vector>

#include <torch/types.h>

namespace mshape::eval {

// Standard normal quantile Φ⁻¹(p), p in (0, 1) (|error| < 1e-12: Acklam's
// rational start refined by two Halley steps on std::erfc).
double normal_quantile(double p);
// Probability mass of the central interval μ ± k·σ of a Gaussian: erf(k/√2).
double central_mass(double k);

// |t − μ| / σ per element: truth, mean, var of equal shapes, var > 0.
// Computed in float64; returns a float64 tensor of the same shape.
torch::Tensor abs_z_scores(const torch::Tensor& truth, const torch::Tensor& mean,
                           const torch::Tensor& var);

// Fraction of |z| <= k over all elements (0..1).
double coverage(const torch::Tensor& abs_z, double k);

struct ReliabilityCurve {
  std::vector<double> expected;  // nominal coverage of each level (0..1)
  std::vector<double> observed;  // fraction of true values inside the interval
  // Mean |observed − expected| over the levels (0 = perfectly calibrated).
  double mean_abs_gap() const;
};

// Observed coverage of the central intervals of nominal mass `levels`
// (each in (0,1)): k = Φ⁻¹((1 + level)/2).
ReliabilityCurve reliability_curve(const torch::Tensor& abs_z, const std::vector<double>& levels);

// `n` levels evenly spaced in (0,1): (i + 0.5)/n, plus 0.6827, 0.9545, 0.99.
std::vector<double> default_levels(int n = 19);

}  // namespace mshape::eval
