#include <torch/torch.h>
#include <catch2/catch.hpp>

#include <limits>

#include "model/combine.h"

using mshape::model::combine_mean;
using mshape::model::combine_product_of_gaussians;

TEST_CASE("product of Gaussians with equal variances is the mean", "[model][combine]") {
  auto means = torch::randn({5, 10}, torch::kFloat64);
  auto vars = torch::full({5, 10}, 0.3, torch::kFloat64);
  auto pc = combine_product_of_gaussians(means, vars);
  CHECK(torch::allclose(pc.mean, means.mean(0), 1e-12, 1e-12));
  CHECK(torch::allclose(pc.var, torch::full({10}, 0.3 / 5, torch::kFloat64), 1e-12, 1e-12));
  auto avg = combine_mean(means, vars);
  CHECK(torch::allclose(avg.mean, pc.mean, 1e-12, 1e-12));
}

TEST_CASE("product of Gaussians ignores a near-infinite variance input", "[model][combine]") {
  auto means = torch::tensor({{1.0, 2.0}, {100.0, -50.0}}, torch::kFloat64);
  auto vars = torch::tensor({{0.5, 0.2}, {1e30, 1e30}}, torch::kFloat64);
  auto pc = combine_product_of_gaussians(means, vars);
  CHECK(pc.mean[0].item<double>() == Approx(1.0).epsilon(1e-12));
  CHECK(pc.mean[1].item<double>() == Approx(2.0).epsilon(1e-12));
  vars[1] = std::numeric_limits<double>::infinity();
  pc = combine_product_of_gaussians(means, vars);
  CHECK(pc.mean[0].item<double>() == 1.0);
  CHECK(pc.var[1].item<double>() == Approx(0.2));
}

TEST_CASE("product of Gaussians hand-computed case", "[model][combine]") {
  // 1D: N(0, 1) x N(3, 2) -> precision 1.5, mean (0*1 + 3*0.5)/1.5 = 1.
  auto pc = combine_product_of_gaussians(torch::tensor({{0.0}, {3.0}}, torch::kFloat32),
                                         torch::tensor({{1.0}, {2.0}}, torch::kFloat32));
  CHECK(pc.mean.item<float>() == Approx(1.0f));
  CHECK(pc.var.item<float>() == Approx(1.0f / 1.5f));
  CHECK(pc.mean.scalar_type() == torch::kFloat32);
}

TEST_CASE("combination rejects bad inputs", "[model][combine]") {
  auto m = torch::zeros({2, 3});
  CHECK_THROWS(combine_product_of_gaussians(m, torch::zeros({2, 3})));
  CHECK_THROWS(combine_product_of_gaussians(m, torch::ones({2, 4})));
  CHECK_THROWS(combine_product_of_gaussians(torch::full({2, 3}, NAN), torch::ones({2, 3})));
  CHECK_THROWS(combine_product_of_gaussians(torch::zeros({0, 3}), torch::ones({0, 3})));
}
