#include "model/combine.h"

#include "core/torch_api.h"

#include <cmath>
#include <limits>
#include <vector>

namespace mshape::model {

namespace {
void check_inputs(const torch::Tensor& means, const torch::Tensor& vars) {
  TORCH_CHECK(means.dim() == 2 && means.size(0) >= 1, "shape means must be [N,D] with N >= 1, got ",
              means.sizes());
  TORCH_CHECK(vars.sizes() == means.sizes(), "shape variances must match means ", means.sizes(),
              ", got ", vars.sizes());
  TORCH_CHECK(torch::isfinite(means).all().item<bool>(), "shape means contain NaN or inf");
  TORCH_CHECK((vars > 0).all().item<bool>(), "shape variances must be positive (and not NaN)");
}
}  // namespace

ShapeGaussian combine_product_of_gaussians(const torch::Tensor& means, const torch::Tensor& vars) {
  check_inputs(means, vars);
  const auto m = means.to(torch::kFloat64);
  // Eqn. 4: precisions add; the mean is the precision-weighted average. An
  // infinite variance gives precision 0, so that image drops out exactly.
  const auto precision = vars.to(torch::kFloat64).reciprocal();
  const auto total = precision.sum(0);
  const auto mean = (precision * m).sum(0) / total;
  return {mean.to(means.scalar_type()), total.reciprocal().to(vars.scalar_type())};
}

ShapeGaussian combine_product_with_prior(const torch::Tensor& means, const torch::Tensor& vars,
                                         double prior_var) {
  check_inputs(means, vars);
  TORCH_CHECK(prior_var > 0 && std::isfinite(prior_var),
              "prior variance must be positive and finite, got ", prior_var);
  const double prior_precision = 1.0 / prior_var;
  const auto m = means.to(torch::kFloat64);
  // Supplementary Eqn. 9 keeps p(β)^(1−N) in the posterior; the paper drops it
  // under a uniform prior. Here it is divided out: each view adds only the
  // information beyond the prior, Λ_n − Λ0.
  const auto precision = vars.to(torch::kFloat64).reciprocal().clamp_min(prior_precision);
  const int64_t n = means.size(0);
  const auto total = precision.sum(0) - double(n - 1) * prior_precision;
  const auto mean = (precision * m).sum(0) / total;
  return {mean.to(means.scalar_type()), total.reciprocal().to(vars.scalar_type())};
}

const char* describe(ShapeCombination how) {
  switch (how) {
    case ShapeCombination::kPc: return "probabilistic combination";
    case ShapeCombination::kMean: return "mean";
    case ShapeCombination::kPcPrior: return "probabilistic combination, prior divided out";
  }
  TORCH_CHECK(false, "describe: unknown combination ", int(how));
}

ShapeGaussian combine_shapes(ShapeCombination how, const torch::Tensor& means,
                             const torch::Tensor& vars, double prior_var) {
  switch (how) {
    case ShapeCombination::kPc: return combine_product_of_gaussians(means, vars);
    case ShapeCombination::kMean: return combine_mean(means, vars);
    case ShapeCombination::kPcPrior: return combine_product_with_prior(means, vars, prior_var);
  }
  TORCH_CHECK(false, "combine_shapes: unknown combination ", int(how));
}

torch::Tensor leave_one_out_chi2(const torch::Tensor& means, const torch::Tensor& vars) {
  check_inputs(means, vars);
  TORCH_CHECK(means.size(0) >= 2, "the leave-one-out test needs N >= 2 images, got ",
              means.size(0));
  TORCH_CHECK(torch::isfinite(vars).all().item<bool>(),
              "shape variances must be finite for the outlier test");
  const int64_t n = means.size(0);
  const auto m = means.to(torch::kFloat64);
  const auto v = vars.to(torch::kFloat64);
  const auto precision = v.reciprocal();
  // Sums over the others through a 0/1 matrix rather than "total minus own":
  // one very confident image would otherwise cancel catastrophically.
  const auto others = 1 - torch::eye(n, torch::kFloat64);
  const auto loo_precision = others.matmul(precision);                 // [N,D]
  const auto loo_mean = others.matmul(precision * m) / loo_precision;  // [N,D]
  return ((m - loo_mean).square() / (v + loo_precision.reciprocal())).sum(1);
}

int64_t OutlierTest::num_outliers() const {
  return outlier.defined() ? outlier.sum().item<int64_t>() : 0;
}

OutlierTest flag_outliers(const torch::Tensor& means, const torch::Tensor& vars, double threshold) {
  check_inputs(means, vars);
  TORCH_CHECK(threshold > 0, "outlier threshold must be > 0, got ", threshold);
  const int64_t n = means.size(0);
  OutlierTest t;
  t.outlier = torch::zeros({n}, torch::kBool);
  if (n == 1) {
    t.chi2 = torch::full({1}, std::numeric_limits<double>::quiet_NaN(), torch::kFloat64);
    return t;
  }
  // One per pass: removing the worst image changes every other image's
  // leave-one-out product, so a second outlier is judged only against the
  // images still kept. The majority cap keeps the test from eating a group.
  const int64_t max_out = (n - 1) / 2;
  std::vector<int64_t> kept(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) kept[size_t(i)] = i;
  torch::Tensor chi2;
  for (;;) {
    const auto idx = torch::tensor(kept, torch::kInt64);
    chi2 = leave_one_out_chi2(means.index_select(0, idx), vars.index_select(0, idx));
    const int64_t flagged = n - int64_t(kept.size());
    if (kept.size() < 3 || flagged >= max_out) break;
    const int64_t worst = chi2.argmax().item<int64_t>();
    if (!(chi2[worst].item<double>() > threshold)) break;
    t.outlier[kept[size_t(worst)]] = true;
    kept.erase(kept.begin() + worst);
  }
  t.inconsistent = chi2.max().item<double>() > threshold;
  t.chi2 = torch::empty({n}, torch::kFloat64);
  const auto idx = torch::tensor(kept, torch::kInt64);
  t.chi2.index_copy_(0, idx, chi2);
  if (int64_t(kept.size()) < n) {
    // A flagged image against the product of all kept ones.
    const auto fused = combine_product_of_gaussians(means.index_select(0, idx).to(torch::kFloat64),
                                                    vars.index_select(0, idx).to(torch::kFloat64));
    const auto m = means.to(torch::kFloat64), v = vars.to(torch::kFloat64);
    const auto all = ((m - fused.mean).square() / (v + fused.var)).sum(1);
    t.chi2.masked_scatter_(t.outlier, all.masked_select(t.outlier));
  }
  return t;
}

ShapeGaussian combine_mean(const torch::Tensor& means, const torch::Tensor& vars) {
  check_inputs(means, vars);
  const double n = static_cast<double>(means.size(0));
  return {means.mean(0), vars.mean(0) / n};
}

}  // namespace mshape::model
