#include "core/torch_api.h"
#include <torch/optim/adam.h>
#include <catch2/catch.hpp>

#include <cmath>
#include <functional>

#include "geometry/rotation.h"
#include "model/losses.h"

namespace m = mshape::model;

namespace {
// Central finite-difference gradient of a scalar function, float64.
torch::Tensor numeric_grad(const std::function<torch::Tensor(const torch::Tensor&)>& f,
                           const torch::Tensor& x, double h = 1e-6) {
  auto g = torch::zeros_like(x);
  auto xf = x.detach().clone().flatten();
  auto gf = g.view(-1);
  for (int64_t i = 0; i < xf.numel(); ++i) {
    auto xp = xf.clone(), xm = xf.clone();
    xp[i] += h;
    xm[i] -= h;
    gf[i] = (f(xp.view_as(x)) - f(xm.view_as(x))).item<double>() / (2 * h);
  }
  return g;
}
torch::Tensor analytic_grad(const std::function<torch::Tensor(const torch::Tensor&)>& f,
                            const torch::Tensor& x) {
  auto xv = x.detach().clone().requires_grad_(true);
  f(xv).backward();
  return xv.grad();
}
}  // namespace

TEST_CASE("Gaussian NLL matches the closed form of Eqn. 5", "[model][losses]") {
  auto mean = torch::tensor({{0.5, -1.0}}, torch::kFloat64);
  auto log_var = torch::tensor({{std::log(0.25), 0.0}}, torch::kFloat64);
  auto target = torch::tensor({{1.0, 1.0}}, torch::kFloat64);
  const double expected = std::log(2 * M_PI * 0.25) + 0.25 / 0.25 + std::log(2 * M_PI) + 4.0;
  CHECK(m::gaussian_nll(mean, log_var, target).item<double>() == Approx(expected).epsilon(1e-12));
}

TEST_CASE("NLL is minimised at the true mean and variance", "[model][losses]") {
  torch::manual_seed(0);
  const double mu = 0.7, sigma = 0.4;
  auto x = (mu + sigma * torch::randn({20000, 1}, torch::kFloat64));
  const double sample_mean = x.mean().item<double>();
  const double sample_var = (x - sample_mean).pow(2).mean().item<double>();
  // Optimise (μ, log σ²) shared across all samples from the prior's (0, 0).
  auto m_ = torch::zeros({1, 1}, torch::kFloat64).requires_grad_(true);
  auto lv = torch::zeros({1, 1}, torch::kFloat64).requires_grad_(true);
  torch::optim::Adam opt({m_, lv}, torch::optim::AdamOptions(0.05));
  for (int it = 0; it < 600; ++it) {
    opt.zero_grad();
    auto loss = m::gaussian_nll(m_.expand({x.size(0), 1}), lv.expand({x.size(0), 1}), x).mean();
    loss.backward();
    opt.step();
  }
  CHECK(m_.item<double>() == Approx(sample_mean).margin(1e-3));
  CHECK(std::exp(lv.item<double>()) == Approx(sample_var).epsilon(1e-2));
  CHECK(sample_mean == Approx(mu).margin(0.02));
  CHECK(sample_var == Approx(sigma * sigma).epsilon(0.05));
  // And the loss is higher at perturbed parameters.
  auto at = [&](double mm, double vv) {
    return m::gaussian_nll(torch::full({x.size(0), 1}, mm, torch::kFloat64),
                           torch::full({x.size(0), 1}, std::log(vv), torch::kFloat64), x)
        .mean()
        .item<double>();
  };
  const double best = at(sample_mean, sample_var);
  CHECK(at(sample_mean + 0.05, sample_var) > best);
  CHECK(at(sample_mean - 0.05, sample_var) > best);
  CHECK(at(sample_mean, sample_var * 1.2) > best);
  CHECK(at(sample_mean, sample_var / 1.2) > best);
}

TEST_CASE("loss gradients match finite differences", "[model][losses]") {
  torch::manual_seed(1);
  auto target = torch::randn({3, 4}, torch::kFloat64);
  auto log_var = torch::randn({3, 4}, torch::kFloat64) * 0.3;
  auto f_mean = [&](const torch::Tensor& mm) { return m::gaussian_nll(mm, log_var, target).sum(); };
  auto x = torch::randn({3, 4}, torch::kFloat64);
  CHECK(torch::allclose(analytic_grad(f_mean, x), numeric_grad(f_mean, x), 1e-6, 1e-6));
  auto f_lv = [&](const torch::Tensor& lv) { return m::gaussian_nll(x, lv, target).sum(); };
  CHECK(torch::allclose(analytic_grad(f_lv, log_var), numeric_grad(f_lv, log_var), 1e-6, 1e-6));

  auto r_target = mshape::geometry::axis_angle_to_matrix(torch::randn({2, 3}, torch::kFloat64));
  auto f_rot = [&](const torch::Tensor& aa) {
    return m::rotation_frobenius_loss(mshape::geometry::axis_angle_to_matrix(aa), r_target).sum();
  };
  auto aa = torch::randn({2, 3}, torch::kFloat64);
  CHECK(torch::allclose(analytic_grad(f_rot, aa), numeric_grad(f_rot, aa), 1e-6, 1e-6));

  auto j_target = torch::randn({2, 5, 2}, torch::kFloat64);
  auto vis = torch::tensor({{1, 0, 1, 1, 0}, {0, 1, 1, 1, 1}}, torch::kFloat64);
  auto f_rep = [&](const torch::Tensor& p) { return m::reprojection_loss(p, j_target, vis).sum(); };
  auto p = torch::randn({2, 3, 5, 2}, torch::kFloat64);
  CHECK(torch::allclose(analytic_grad(f_rep, p), numeric_grad(f_rep, p), 1e-6, 1e-6));
}

TEST_CASE("rotation loss is zero for equal rotations and 8 for opposite half-turns",
          "[model][losses]") {
  auto r = mshape::geometry::axis_angle_to_matrix(torch::randn({4, 3}, torch::kFloat64));
  CHECK(m::rotation_frobenius_loss(r, r).abs().max().item<double>() < 1e-12);
  // R(π about x) vs I: ‖diag(0,-2,-2)‖² = 8.
  auto eye = torch::eye(3, torch::kFloat64).unsqueeze(0);
  auto rx =
      mshape::geometry::axis_angle_to_matrix(torch::tensor({{M_PI, 0.0, 0.0}}, torch::kFloat64));
  CHECK(m::rotation_frobenius_loss(rx, eye).item<double>() == Approx(8.0).epsilon(1e-6));
}

TEST_CASE("reprojection loss masks invisible joints and averages samples", "[model][losses]") {
  auto target = torch::zeros({1, 2, 2});
  auto pred = torch::zeros({1, 2, 2, 2});
  pred[0][0][0] = torch::tensor({1.0f, 0.0f});  // sample 0, joint 0: error 1
  pred[0][1][0] = torch::tensor({0.0f, 2.0f});  // sample 1, joint 0: error 4
  pred[0][0][1] = torch::tensor({5.0f, 5.0f});  // joint 1 is invisible
  auto vis = torch::tensor({{1.0f, 0.0f}});
  CHECK(m::reprojection_loss(pred, target, vis).item<float>() == Approx(2.5f));
}

TEST_CASE("reparameterised samples have the predicted moments and carry gradients",
          "[model][losses]") {
  auto mean = torch::tensor({{1.0, -2.0}}, torch::kFloat64).requires_grad_(true);
  auto log_var =
      torch::tensor({{std::log(0.04), std::log(9.0)}}, torch::kFloat64).requires_grad_(true);
  auto gen = at::detail::createCPUGenerator(123);
  auto s = m::sample_gaussian(mean, log_var, 40000, gen);
  REQUIRE(s.sizes() == torch::IntArrayRef({1, 40000, 2}));
  auto sm = s.mean(1), sv = s.var(1);
  CHECK(sm[0][0].item<double>() == Approx(1.0).margin(0.01));
  CHECK(sm[0][1].item<double>() == Approx(-2.0).margin(0.05));
  CHECK(sv[0][0].item<double>() == Approx(0.04).epsilon(0.03));
  CHECK(sv[0][1].item<double>() == Approx(9.0).epsilon(0.03));
  s.sum().backward();
  CHECK(mean.grad()[0][0].item<double>() == Approx(40000.0));
  // Same generator seed, same samples.
  auto a = m::sample_gaussian(mean, log_var, 3, at::detail::createCPUGenerator(7));
  auto b = m::sample_gaussian(mean, log_var, 3, at::detail::createCPUGenerator(7));
  CHECK(torch::equal(a, b));
}
