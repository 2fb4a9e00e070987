#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <cmath>

#include "eval/calibration.h"

namespace e = mshape::eval;

TEST_CASE("normal quantiles and central masses have their textbook values", "[eval][calibration]") {
  CHECK(e::normal_quantile(0.5) == Approx(0.0).margin(1e-12));
  CHECK(e::normal_quantile(0.975) == Approx(1.959963984540054).epsilon(1e-11));
  CHECK(e::normal_quantile(0.8413447460685429) == Approx(1.0).epsilon(1e-11));
  CHECK(e::normal_quantile(1e-6) == Approx(-4.753424308822899).epsilon(1e-10));
  CHECK(e::normal_quantile(1 - 1e-9) == Approx(5.997807015007686).epsilon(1e-9));
  CHECK(e::central_mass(1.0) == Approx(0.6826894921370859).epsilon(1e-12));
  CHECK(e::central_mass(2.0) == Approx(0.9544997361036416).epsilon(1e-12));
  CHECK(e::central_mass(e::normal_quantile(0.5 * (1 + 0.9))) == Approx(0.9).epsilon(1e-10));
  CHECK_THROWS(e::normal_quantile(0.0));
  CHECK_THROWS(e::normal_quantile(1.0));
}

TEST_CASE("z-scores and coverage by hand", "[eval][calibration]") {
  auto z = e::abs_z_scores(torch::tensor({1.0, 3.0, -1.0}), torch::tensor({0.0, 0.0, 0.0}),
                           torch::tensor({1.0, 4.0, 0.25}));
  CHECK(z[0].item<double>() == Approx(1.0));
  CHECK(z[1].item<double>() == Approx(1.5));
  CHECK(z[2].item<double>() == Approx(2.0));
  // |z| <= k counts the boundary as inside.
  auto zz = torch::tensor({0.5, 1.0, 1.5, 2.5}, torch::kFloat64);
  CHECK(e::coverage(zz, 1.0) == Approx(0.5));
  CHECK(e::coverage(zz, 2.0) == Approx(0.75));
  // Level 0.6: k = Φ⁻¹(0.8) = 0.8416, only 0.5 is inside; level 0.9: k = 1.645.
  auto curve = e::reliability_curve(zz, {0.6, 0.9});
  REQUIRE(curve.observed.size() == 2);
  CHECK(curve.observed[0] == Approx(0.25));
  CHECK(curve.observed[1] == Approx(0.75));
  CHECK(curve.mean_abs_gap() == Approx((0.35 + 0.15) / 2));
  CHECK_THROWS(e::abs_z_scores(torch::ones({2}), torch::ones({2}), torch::zeros({2})));
}

TEST_CASE("calibrated Gaussians cover 68.3 / 95.4 %, over-confident ones less",
          "[eval][calibration]") {
  torch::manual_seed(5);
  const int64_t n = 200000;
  auto mean = torch::randn({n}, torch::kFloat64) * 3;
  auto sd = torch::rand({n}, torch::kFloat64) + 0.1;
  auto truth = mean + sd * torch::randn({n}, torch::kFloat64);
  auto z = e::abs_z_scores(truth, mean, sd * sd);
  CHECK(e::coverage(z, 1.0) == Approx(0.6827).margin(0.005));
  CHECK(e::coverage(z, 2.0) == Approx(0.9545).margin(0.003));
  auto curve = e::reliability_curve(z, e::default_levels());
  CHECK(curve.mean_abs_gap() < 0.005);
  // Reported σ half the true one: |z| doubles, so P(|Z| <= 1/2) = 38.3 % fall in "1σ".
  auto z_over = e::abs_z_scores(truth, mean, sd * sd / 4);
  CHECK(e::coverage(z_over, 1.0) == Approx(0.3829).margin(0.005));
  auto c_over = e::reliability_curve(z_over, e::default_levels());
  for (size_t i = 0; i < c_over.expected.size(); ++i)
    CHECK(c_over.observed[i] < c_over.expected[i]);
}

TEST_CASE("default reliability levels are sorted and include 1 and 2 sigma",
          "[eval][calibration]") {
  auto l = e::default_levels(10);
  CHECK(l.size() == 13);
  CHECK(std::is_sorted(l.begin(), l.end()));
  CHECK(std::find(l.begin(), l.end(), 0.6827) != l.end());
  CHECK(std::find(l.begin(), l.end(), 0.9545) != l.end());
}
