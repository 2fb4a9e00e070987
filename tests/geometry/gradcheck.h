#pragma once
// Finite-difference gradient check for tests (float64), in the spirit of
// torch.autograd.gradcheck: for random output weights v, compares the
// autograd gradient of sum(v * f(x)) with central differences in every input
// element.

#include "core/torch_api.h"
#include <torch/autograd.h>

#include <functional>
#include <string>
#include <vector>

namespace mshape::test {

// Returns the largest |analytic − numeric| / (atol + rtol·|numeric|) over all
// inputs and `trials` random projections; <= 1 means the check passed.
inline double gradcheck_error(
    const std::function<torch::Tensor(const std::vector<torch::Tensor>&)>& f,
    std::vector<torch::Tensor> inputs, double eps = 1e-6, double atol = 1e-7, double rtol = 1e-5,
    int trials = 2) {
  for (auto& x : inputs) x = x.detach().to(torch::kFloat64).clone().requires_grad_(true);
  double worst = 0.0;
  torch::manual_seed(1234);
  for (int t = 0; t < trials; ++t) {
    auto out = f(inputs);
    auto v = torch::randn_like(out);
    auto grads = torch::autograd::grad({(out * v).sum()}, inputs, {}, false, false, true);
    torch::NoGradGuard ng;
    for (size_t k = 0; k < inputs.size(); ++k) {
      auto analytic = grads[k].defined() ? grads[k] : torch::zeros_like(inputs[k]);
      auto flat = inputs[k].view(-1);
      auto an = analytic.reshape(-1);
      for (int64_t i = 0; i < flat.numel(); ++i) {
        const double x0 = flat[i].item<double>();
        flat[i] = x0 + eps;
        const double fp = (f(inputs) * v).sum().item<double>();
        flat[i] = x0 - eps;
        const double fm = (f(inputs) * v).sum().item<double>();
        flat[i] = x0;
        const double num = (fp - fm) / (2 * eps);
        const double err = std::abs(an[i].item<double>() - num) / (atol + rtol * std::abs(num));
        worst = std::max(worst, err);
      }
    }
  }
  return worst;
}

}  // namespace mshape::test
