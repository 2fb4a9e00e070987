#include "eval/calibration.h"

#include "core/torch_api.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace mshape::eval {

double normal_quantile(double p) {
  MSHAPE_CHECK(p > 0.0 && p < 1.0, "normal_quantile: p must be in (0,1), got ", p);
  // Acklam's rational approximation (relative error ~1e-9) as the start.
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,  -2.759285104469687e+02,
                             1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01, -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  const double lo = 0.02425, hi = 1 - lo;
  double x;
  if (p < lo) {
    const double q = std::sqrt(-2 * std::log(p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  } else if (p <= hi) {
    const double q = p - 0.5, r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
  } else {
    const double q = std::sqrt(-2 * std::log(1 - p));
    x = -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  // Halley refinement on Φ(x) − p with Φ(x) = erfc(−x/√2)/2.
  for (int it = 0; it < 2; ++it) {
    const double e = 0.5 * std::erfc(-x / std::sqrt(2.0)) - p;
    const double u = e * std::sqrt(2 * M_PI) * std::exp(x * x / 2);
    x = x - u / (1 + x * u / 2);
  }
  return x;
}

double central_mass(double k) { return std::erf(k / std::sqrt(2.0)); }

torch::Tensor abs_z_scores(const torch::Tensor& truth, const torch::Tensor& mean,
                           const torch::Tensor& var) {
  TORCH_CHECK(truth.sizes() == mean.sizes() && mean.sizes() == var.sizes(),
              "abs_z_scores: truth, mean and var must have equal shapes, got ", truth.sizes(), ", ",
              mean.sizes(), ", ", var.sizes());
  const auto v = var.to(torch::kFloat64);
  TORCH_CHECK((v > 0).all().item<bool>(), "abs_z_scores: variances must be > 0");
  return (truth.to(torch::kFloat64) - mean.to(torch::kFloat64)).abs() / v.sqrt();
}

double coverage(const torch::Tensor& abs_z, double k) {
  TORCH_CHECK(abs_z.numel() > 0, "coverage: no values");
  return (abs_z <= k).to(torch::kFloat64).mean().item<double>();
}

double ReliabilityCurve::mean_abs_gap() const {
  if (expected.empty()) return 0.0;
  double s = 0;
  for (size_t i = 0; i < expected.size(); ++i) s += std::abs(observed[i] - expected[i]);
  return s / double(expected.size());
}

ReliabilityCurve reliability_curve(const torch::Tensor& abs_z, const std::vector<double>& levels) {
  ReliabilityCurve c;
  // Sorting once makes every level a binary search instead of a pass.
  const auto sorted = std::get<0>(abs_z.reshape(-1).to(torch::kFloat64).contiguous().sort());
  const double* z = sorted.data_ptr<double>();
  const int64_t n = sorted.numel();
  TORCH_CHECK(n > 0, "reliability_curve: no values");
  for (double level : levels) {
    MSHAPE_CHECK(level > 0 && level < 1, "reliability_curve: levels must be in (0,1), got ", level);
    const double k = normal_quantile(0.5 * (1 + level));
    const int64_t inside = std::upper_bound(z, z + n, k) - z;
    c.expected.push_back(level);
    c.observed.push_back(double(inside) / double(n));
  }
  return c;
}

std::vector<double> default_levels(int n) {
  MSHAPE_CHECK(n >= 1, "default_levels: n must be >= 1");
  std::vector<double> l;
  for (int i = 0; i < n; ++i) l.push_back((i + 0.5) / n);
  for (double extra : {0.6827, 0.9545, 0.99}) l.push_back(extra);
  std::sort(l.begin(), l.end());
  return l;
}

}  // namespace mshape::eval
