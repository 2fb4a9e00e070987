#include "core/torch_api.h"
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

TEST_CASE("rotation geodesic error is the angle of the relative rotation", "[eval][metrics]") {
  namespace g = mshape::geometry;
  torch::manual_seed(3);
  // R·R(δ) against R: the angle is |δ|, for angles from ~0 to ~π (accurate at both ends).
  const auto r = g::axis_angle_to_matrix(torch::randn({6, 3}, torch::kFloat64));
  auto axis = torch::randn({6, 3}, torch::kFloat64);
  axis = axis / axis.norm(2, 1, true);
  const auto angle = torch::tensor({1e-7, 1e-3, 0.5, 1.7, 3.0, M_PI - 1e-6}, torch::kFloat64);
  const auto d = g::axis_angle_to_matrix(axis * angle.unsqueeze(1));
  const auto err = e::rotation_geodesic_error(torch::matmul(r, d), r);
  CHECK(err.sizes() == torch::IntArrayRef({6}));
  CHECK((err - angle).abs().max().item<double>() < 1e-9);
  // Symmetric, zero on itself, and unchanged by a common change of frame
  // (body -> camera: diag(1,-1,-1)·R).
  CHECK((e::rotation_geodesic_error(r, torch::matmul(r, d)) - angle).abs().max().item<double>() <
        1e-9);
  CHECK(e::rotation_geodesic_error(r, r).abs().max().item<double>() < 1e-12);
  const auto flip = torch::diag(torch::tensor({1.0, -1.0, -1.0}, torch::kFloat64));
  CHECK((e::rotation_geodesic_error(torch::matmul(flip, torch::matmul(r, d)),
                                    torch::matmul(flip, r)) -
         angle)
            .abs()
            .max()
            .item<double>() < 1e-9);
  // Leading batch dimensions and float32.
  const auto r4 = r.view({2, 3, 3, 3}).to(torch::kFloat);
  CHECK(e::rotation_geodesic_error(r4, r4).sizes() == torch::IntArrayRef({2, 3}));
  // Hand value: 90° about z against the identity.
  const auto rz =
      torch::tensor({{0.0, -1.0, 0.0}, {1.0, 0.0, 0.0}, {0.0, 0.0, 1.0}}, torch::kFloat64);
  CHECK(e::rotation_geodesic_error(rz, torch::eye(3, torch::kFloat64)).item<double>() ==
        Approx(M_PI / 2));
  CHECK_THROWS(e::rotation_geodesic_error(r, r.slice(0, 0, 3)));
}
