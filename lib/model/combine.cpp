#include "model/combine.h"

#include <torch/torch.h>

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

ShapeGaussian combine_mean(const torch::Tensor& means, const torch::Tensor& vars) {
  check_inputs(means, vars);
  const double n = static_cast<double>(means.size(0));
  return {means.mean(0), vars.mean(0) / n};
}

}  // namespace mshape::model
