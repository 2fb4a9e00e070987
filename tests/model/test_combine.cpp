#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <limits>

#include "model/combine.h"

using mshape::model::combine_mean;
using mshape::model::combine_product_of_gaussians;
using mshape::model::combine_product_with_prior;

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

using mshape::model::flag_outliers;
using mshape::model::leave_one_out_chi2;

TEST_CASE("product with the prior divided out is the exact conjugate posterior",
          "[model][combine]") {
  // Views that are each the prior times an independent Gaussian likelihood
  // N(y_n, r_n): the exact group posterior is the prior times every likelihood.
  torch::manual_seed(3);
  const double prior_var = 2.25;
  const int64_t n = 4, d = 10;
  const auto y = torch::randn({n, d}, torch::kFloat64) * 2;
  const auto r = torch::rand({n, d}, torch::kFloat64) * 3 + 0.1;
  const auto view_precision = 1.0 / prior_var + r.reciprocal();
  const auto view_var = view_precision.reciprocal();
  const auto view_mean = view_var * (y / r);  // the prior's mean is 0
  const auto exact_precision = 1.0 / prior_var + r.reciprocal().sum(0);
  const auto exact_mean = (y / r).sum(0) / exact_precision;
  const auto g = combine_product_with_prior(view_mean, view_var, prior_var);
  CHECK(torch::allclose(g.var, exact_precision.reciprocal(), 1e-12, 1e-12));
  CHECK(torch::allclose(g.mean, exact_mean, 1e-12, 1e-12));
  // The paper's product counts the prior four times: narrower than the truth.
  const auto pc = combine_product_of_gaussians(view_mean, view_var);
  CHECK((pc.var < g.var).all().item<bool>());
}

TEST_CASE("product with the prior divided out: uninformative views, one view, bad prior",
          "[model][combine]") {
  // Every view is the prior itself: the group knows nothing more than one view.
  const auto zeros = torch::zeros({4, 3}, torch::kFloat64);
  const auto prior = torch::full({4, 3}, 2.25, torch::kFloat64);
  const auto g = combine_product_with_prior(zeros, prior, 2.25);
  CHECK(torch::allclose(g.var, torch::full({3}, 2.25, torch::kFloat64), 1e-12, 1e-12));
  CHECK(torch::allclose(g.mean, torch::zeros({3}, torch::kFloat64), 0, 1e-12));
  // A view wider than the prior adds no precision (floored at the prior's): the
  // fused variance is the other view's; its mean still enters, at the prior's weight.
  const auto means = torch::tensor({{0.7, -1.0}, {5.0, 5.0}}, torch::kFloat64);
  const auto vars = torch::tensor({{0.5, 1.0}, {9.0, 1e30}}, torch::kFloat64);
  const auto one = combine_product_with_prior(means.slice(0, 0, 1), vars.slice(0, 0, 1), 2.25);
  const auto two = combine_product_with_prior(means, vars, 2.25);
  CHECK(torch::allclose(two.var, one.var, 1e-12, 1e-12));
  // (the mean: 0.7 · (1/0.5) + 5 · (1/2.25) over the fused precision 1/0.5)
  CHECK(two.mean[0].item<double>() == Approx((0.7 / 0.5 + 5.0 / 2.25) * 0.5).epsilon(1e-12));
  // One image: its own mean, its variance capped at the prior's.
  const auto single = combine_product_with_prior(means.slice(0, 1, 2), vars.slice(0, 1, 2), 2.25);
  CHECK(torch::allclose(single.mean, means[1], 1e-12, 1e-12));
  CHECK(torch::allclose(single.var, torch::full({2}, 2.25, torch::kFloat64), 1e-12, 1e-12));
  // float32 in, float32 out.
  CHECK(combine_product_with_prior(means.to(torch::kFloat), vars.to(torch::kFloat), 2.25)
            .mean.scalar_type() == torch::kFloat);
  CHECK_THROWS_WITH(combine_product_with_prior(means, vars, 0.0),
                    Catch::Contains("prior variance must be positive and finite"));
  CHECK_THROWS_WITH(
      combine_product_with_prior(means, vars, std::numeric_limits<double>::infinity()),
      Catch::Contains("prior variance must be positive and finite"));
  CHECK_THROWS_WITH(combine_product_with_prior(means, -vars, 2.25),
                    Catch::Contains("shape variances must be positive"));
}

TEST_CASE("leave-one-out chi2 hand-computed case", "[model][combine][outliers]") {
  // 1D: N(0,1), N(0,1), N(6,1). Image 3 against N(0,1)xN(0,1) = N(0, 1/2):
  // 36 / (1 + 1/2) = 24. Image 1 against N(0,1)xN(6,1) = N(3, 1/2): 9 / 1.5 = 6.
  const auto chi2 = leave_one_out_chi2(torch::tensor({{0.0}, {0.0}, {6.0}}, torch::kFloat32),
                                       torch::ones({3, 1}, torch::kFloat32));
  CHECK(chi2.scalar_type() == torch::kFloat64);
  CHECK(chi2[0].item<double>() == Approx(6.0));
  CHECK(chi2[1].item<double>() == Approx(6.0));
  CHECK(chi2[2].item<double>() == Approx(24.0));
  // Dimensions add.
  const auto two =
      leave_one_out_chi2(torch::tensor({{0.0, 0.0}, {0.0, 0.0}, {6.0, 6.0}}), torch::ones({3, 2}));
  CHECK(two[2].item<double>() == Approx(48.0));
}

TEST_CASE("leave-one-out chi2 is chi-squared with D dof for one body",
          "[model][combine][outliers]") {
  // Calibrated Gaussians of one body: mu_n = beta + sigma_n * eps with
  // per-image, per-dimension sigma_n. Mean D, variance 2D, and the upper
  // tail at chi2_10(0.95) = 18.307 holds 5 %.
  torch::manual_seed(11);
  const int64_t groups = 4000, n = 4, d = 10;
  std::vector<torch::Tensor> all;
  for (int64_t g = 0; g < groups; ++g) {
    const auto beta = torch::randn({1, d}, torch::kFloat64);
    const auto var = torch::rand({n, d}, torch::kFloat64) * 0.5 + 0.01;
    all.push_back(
        leave_one_out_chi2(beta + var.sqrt() * torch::randn({n, d}, torch::kFloat64), var));
  }
  const auto chi2 = torch::cat(all);
  CHECK(chi2.mean().item<double>() == Approx(10.0).margin(0.15));
  CHECK(chi2.var().item<double>() == Approx(20.0).margin(1.5));
  CHECK((chi2 > 18.307).to(torch::kFloat64).mean().item<double>() == Approx(0.05).margin(0.008));
}

TEST_CASE("flag_outliers: one per pass, a majority kept, pairs not resolved",
          "[model][combine][outliers]") {
  auto group = [](std::vector<double> x) {
    return torch::tensor(x, torch::kFloat64).view({-1, 1}).expand({-1, 3}).contiguous();
  };
  const auto ones = [](int64_t n) { return torch::full({n, 3}, 0.1, torch::kFloat64); };
  SECTION("one odd image in five") {
    const auto t = flag_outliers(group({0.0, 0.1, -0.1, 0.05, 3.0}), ones(5), 30);
    CHECK(t.num_outliers() == 1);
    CHECK(t.outlier[4].item<bool>());
    CHECK_FALSE(t.inconsistent);
    // The flagged image is scored against the four kept ones, which agree.
    CHECK(t.chi2[4].item<double>() > 100);
    CHECK(t.chi2.slice(0, 0, 4).max().item<double>() < 30);
  }
  SECTION("two odd images in five: both, one pass each") {
    const auto t = flag_outliers(group({0.0, 3.0, 0.1, -2.5, 0.05}), ones(5), 30);
    CHECK(t.num_outliers() == 2);
    CHECK(t.outlier[1].item<bool>());
    CHECK(t.outlier[3].item<bool>());
    CHECK_FALSE(t.inconsistent);
  }
  SECTION("two odd images in four: at most one, and the rest is inconsistent") {
    const auto t = flag_outliers(group({0.0, 3.0, 0.1, -3.0}), ones(4), 30);
    CHECK(t.num_outliers() == 1);
    CHECK(t.inconsistent);
  }
  SECTION("a consistent group: nothing") {
    const auto t = flag_outliers(group({0.0, 0.1, -0.1}), ones(3), 30);
    CHECK(t.num_outliers() == 0);
    CHECK_FALSE(t.inconsistent);
    CHECK(torch::allclose(t.chi2, leave_one_out_chi2(group({0.0, 0.1, -0.1}), ones(3))));
  }
  SECTION("a pair cannot say which: nothing flagged, reported inconsistent") {
    const auto t = flag_outliers(group({0.0, 3.0}), ones(2), 30);
    CHECK(t.num_outliers() == 0);
    CHECK(t.inconsistent);
    CHECK(t.chi2[0].item<double>() == Approx(t.chi2[1].item<double>()));
  }
  SECTION("one image: nothing to test") {
    const auto t = flag_outliers(group({1.0}), ones(1), 30);
    CHECK(t.num_outliers() == 0);
    CHECK_FALSE(t.inconsistent);
    CHECK(std::isnan(t.chi2[0].item<double>()));
  }
}

TEST_CASE("outlier test rejects bad inputs", "[model][combine][outliers]") {
  const auto m = torch::zeros({3, 2}), v = torch::ones({3, 2});
  CHECK_THROWS(leave_one_out_chi2(torch::zeros({1, 2}), torch::ones({1, 2})));
  CHECK_THROWS(leave_one_out_chi2(m, torch::full({3, 2}, INFINITY)));
  CHECK_THROWS(leave_one_out_chi2(m, torch::zeros({3, 2})));
  CHECK_THROWS(leave_one_out_chi2(m, torch::ones({3, 3})));
  CHECK_THROWS(flag_outliers(m, v, 0));
  CHECK_THROWS(flag_outliers(torch::full({3, 2}, NAN), v, 30));
}
