#include <torch/torch.h>
#include <catch2/catch.hpp>

#include "eval/metrics.h"
#include "geometry/rotation.h"

namespace e = mshape::eval;

TEST_CASE("a scaled, shifted copy has zero SC error", "[eval][metrics]") {
  torch::manual_seed(0);
  auto t = torch::randn({3, 50, 3}, torch::kFloat64);
  auto p = t * 1.7 + torch::tensor({0.3, -2.0, 5.0}, torch::kFloat64);
  CHECK(e::error_sc(p, t).abs().max().item<double>() < 1e-12);
  // ... but a rotated copy does not.
  auto r =
      mshape::geometry::axis_angle_to_matrix(torch::tensor({{0.0, 0.5, 0.0}}, torch::kFloat64));
  auto pr = torch::matmul(t, r.transpose(1, 2));
  CHECK(e::error_sc(pr, t).min().item<double>() > 1e-3);
}

TEST_CASE("a rotated, scaled, shifted copy has zero PA error", "[eval][metrics]") {
  torch::manual_seed(1);
  auto t = torch::randn({4, 30, 3}, torch::kFloat64);
  auto r = mshape::geometry::axis_angle_to_matrix(torch::randn({4, 3}, torch::kFloat64));
  auto p = 0.6 * torch::matmul(t, r.transpose(1, 2)) + torch::randn({4, 1, 3}, torch::kFloat64);
  CHECK(e::error_pa(p, t).abs().max().item<double>() < 1e-9);
}

TEST_CASE("Procrustes never reflects", "[eval][metrics]") {
  torch::manual_seed(2);
  auto t = torch::randn({1, 40, 3}, torch::kFloat64);
  auto mirrored = t * torch::tensor({-1.0, 1.0, 1.0}, torch::kFloat64);
  auto aligned = e::procrustes_align(mirrored, t);
  // A reflection would give zero error; a proper rotation cannot.
  CHECK(e::mean_point_error(aligned, t).item<double>() > 1e-2);
  // The alignment is a proper similarity: distances scale uniformly, orientation kept.
  auto a = aligned[0], m = mirrored[0];
  auto da = (a[1] - a[0]).cross(a[2] - a[0]).dot(a[3] - a[0]);
  auto dm = (m[1] - m[0]).cross(m[2] - m[0]).dot(m[3] - m[0]);
  CHECK(da.item<double>() * dm.item<double>() > 0);
}

TEST_CASE("hand-computed errors", "[eval][metrics]") {
  // Two points; prediction offset by (0,0,1): mean error 1.
  auto t = torch::tensor({{{0.0, 0.0, 0.0}, {1.0, 0.0, 0.0}}}, torch::kFloat64);
  auto p = t + torch::tensor({0.0, 0.0, 1.0}, torch::kFloat64);
  CHECK(e::mean_point_error(p, t).item<double>() == Approx(1.0));
  // SC removes a pure translation.
  CHECK(e::error_sc(p, t).item<double>() == Approx(0.0).margin(1e-12));
  // Target {0,2} on x, prediction {0,1} on y: SC -> centred, scaled to rms 1:
  // P' = (±0.5 on y)·2 + (1,0,0) = (1,∓1,0); errors to (0,0,0),(2,0,0): √2 each.
  auto t2 = torch::tensor({{{0.0, 0.0, 0.0}, {2.0, 0.0, 0.0}}}, torch::kFloat64);
  auto p2 = torch::tensor({{{0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}}}, torch::kFloat64);
  CHECK(e::error_sc(p2, t2).item<double>() == Approx(std::sqrt(2.0)));
}
