#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <cmath>

#include "geometry/projection.h"
#include "geometry/rotation.h"
#include "gradcheck.h"

namespace g = mshape::geometry;
using mshape::test::gradcheck_error;

namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

double max_abs(const torch::Tensor& t) { return t.abs().max().item<double>(); }

// Random unit axes [n,3] scaled to the given angle.
torch::Tensor axes_with_angle(int64_t n, double angle, uint64_t seed) {
  auto gen = at::detail::createCPUGenerator(seed);
  auto a = torch::randn({n, 3}, gen, kF64);
  return a / a.norm(2, -1, true) * angle;
}

// Rotation about a unit axis by the exact closed form, for reference.
torch::Tensor reference_rotation(const torch::Tensor& aa) {
  auto angle = aa.norm(2, -1, true);
  auto n = aa / angle;
  auto out = torch::empty({aa.size(0), 3, 3}, kF64);
  for (int64_t b = 0; b < aa.size(0); ++b) {
    const double t = angle[b][0].item<double>(), c = std::cos(t), s = std::sin(t);
    const double x = n[b][0].item<double>(), y = n[b][1].item<double>(), z = n[b][2].item<double>();
    const double m[9] = {c + x * x * (1 - c),     x * y * (1 - c) - z * s, x * z * (1 - c) + y * s,
                         y * x * (1 - c) + z * s, c + y * y * (1 - c),     y * z * (1 - c) - x * s,
                         z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)};
    for (int i = 0; i < 9; ++i) out[b][i / 3][i % 3] = m[i];
  }
  return out;
}

}  // namespace

TEST_CASE("axis_angle_to_matrix matches the closed form and is a rotation", "[geometry]") {
  auto aa = axes_with_angle(16, 1.3, 1);
  aa[0] = torch::tensor({0.0, 0.0, M_PI / 2}, kF64);
  auto r = g::axis_angle_to_matrix(aa);
  REQUIRE(r.sizes() == torch::IntArrayRef({16, 3, 3}));
  CHECK(max_abs(r - reference_rotation(aa)) < 1e-14);
  auto eye = torch::eye(3, kF64);
  CHECK(max_abs(torch::matmul(r, r.transpose(1, 2)) - eye) < 1e-14);
  CHECK(max_abs(torch::linalg_det(r) - 1) < 1e-14);
  // 90 degrees about z maps x to y.
  auto xz = torch::matmul(r[0], torch::tensor({1.0, 0.0, 0.0}, kF64));
  CHECK(max_abs(xz - torch::tensor({0.0, 1.0, 0.0}, kF64)) < 1e-7);
  // Zero vector gives exactly the identity; extra batch dimensions work.
  auto z = g::axis_angle_to_matrix(torch::zeros({2, 4, 3}, kF64));
  REQUIRE(z.sizes() == torch::IntArrayRef({2, 4, 3, 3}));
  CHECK(max_abs(z - eye) == 0.0);
  // float32 stays float32.
  CHECK(g::axis_angle_to_matrix(aa.to(torch::kFloat32)).scalar_type() == torch::kFloat32);
  CHECK_THROWS_WITH(g::axis_angle_to_matrix(torch::zeros({4, 2})),
                    Catch::Contains("axis_angle_to_matrix") && Catch::Contains("axis_angle"));
}

TEST_CASE("smplx-convention Rodrigues", "[geometry]") {
  auto aa = axes_with_angle(16, 1.3, 1);
  auto r = g::axis_angle_to_matrix_smplx(aa);
  CHECK(max_abs(r - g::axis_angle_to_matrix(aa)) < 1e-7);
  CHECK(max_abs(r - g::axis_angle_to_matrix(aa)) > 0.0);  // the 1e-8 offset is there
  CHECK(max_abs(g::axis_angle_to_matrix_smplx(torch::zeros({3, 3}, kF64)) - torch::eye(3, kF64)) ==
        0.0);
  auto tiny = axes_with_angle(8, 1e-9, 2);
  CHECK(max_abs(g::axis_angle_to_matrix_smplx(tiny) - g::axis_angle_to_matrix(tiny)) < 1e-17);
  auto f = [](const std::vector<torch::Tensor>& x) { return g::axis_angle_to_matrix_smplx(x[0]); };
  CHECK(gradcheck_error(f, {axes_with_angle(4, 2.0, 3)}) <= 1.0);
  CHECK(gradcheck_error(f, {torch::zeros({2, 3}, kF64)}, 1e-7) <= 1.0);
}

TEST_CASE("axis-angle round trip is exact near 0 and near pi", "[geometry]") {
  for (double angle : {1e-9, 1e-4, 0.3, 1.5, 2.5, M_PI - 1e-3, M_PI - 1e-6}) {
    INFO("angle " << angle);
    auto aa = axes_with_angle(64, angle, 7);
    auto back = g::matrix_to_axis_angle(g::axis_angle_to_matrix(aa));
    // Relative to the angle: near 0 the answer must keep its tiny magnitude.
    CHECK(max_abs(back - aa) / angle < 1e-9);
    CHECK(max_abs(back.norm(2, -1) - angle) / angle < 1e-9);
  }
  SECTION("exactly pi: either sign of the axis") {
    auto aa = axes_with_angle(64, M_PI, 9);
    auto r = reference_rotation(aa);
    auto back = g::matrix_to_axis_angle(r);
    auto err = torch::minimum((back - aa).abs().amax(-1), (back + aa).abs().amax(-1));
    CHECK(err.max().item<double>() < 1e-9);
    // Axis-aligned pi rotations (diagonal matrices, antisymmetric part 0).
    auto diag = torch::diag(torch::tensor({1.0, -1.0, -1.0}, kF64)).unsqueeze(0);
    auto b = g::matrix_to_axis_angle(diag);
    CHECK(max_abs(b.abs() - torch::tensor({{M_PI, 0.0, 0.0}}, kF64)) < 1e-12);
  }
  SECTION("identity gives zero") {
    CHECK(max_abs(g::matrix_to_axis_angle(torch::eye(3, kF64).unsqueeze(0))) == 0.0);
  }
  SECTION("float32") {
    for (double angle : {1e-4, 1.0, M_PI - 1e-2}) {
      auto aa = axes_with_angle(64, angle, 11).to(torch::kFloat32);
      auto back = g::matrix_to_axis_angle(g::axis_angle_to_matrix(aa));
      CHECK(back.scalar_type() == torch::kFloat32);
      CHECK(max_abs(back - aa) < 2e-4);
    }
  }
}

TEST_CASE("6D representation round trip and orthonormalisation", "[geometry]") {
  auto r = g::axis_angle_to_matrix(axes_with_angle(32, 2.0, 3));
  auto six = g::matrix_to_rot6d(r);
  REQUIRE(six.sizes() == torch::IntArrayRef({32, 6}));
  // Layout: [3,2] row-major = the first two columns.
  CHECK(six[0][0].item<double>() == r[0][0][0].item<double>());
  CHECK(six[0][1].item<double>() == r[0][0][1].item<double>());
  CHECK(six[0][2].item<double>() == r[0][1][0].item<double>());
  CHECK(max_abs(g::rot6d_to_matrix(six) - r) < 1e-14);
  // Any (non-degenerate) 6-vector gives a proper rotation.
  auto m = g::rot6d_to_matrix(torch::randn({32, 6}, kF64));
  CHECK(max_abs(torch::matmul(m, m.transpose(1, 2)) - torch::eye(3, kF64)) < 1e-13);
  CHECK(max_abs(torch::linalg_det(m) - 1) < 1e-13);
}

TEST_CASE("rotation gradients match finite differences", "[geometry]") {
  auto rodrigues = [](const std::vector<torch::Tensor>& x) {
    return g::axis_angle_to_matrix(x[0]);
  };
  CHECK(gradcheck_error(rodrigues, {axes_with_angle(4, 1.1, 5)}) <= 1.0);
  CHECK(gradcheck_error(rodrigues, {axes_with_angle(4, M_PI - 1e-6, 5)}) <= 1.0);
  CHECK(gradcheck_error(rodrigues, {axes_with_angle(4, 1e-4, 5)}) <= 1.0);
  // At exactly 0 the derivative is the skew map (dR = [dθ]×).
  CHECK(gradcheck_error(rodrigues, {torch::zeros({2, 3}, kF64)}, 1e-7) <= 1.0);

  auto inverse = [](const std::vector<torch::Tensor>& x) {
    return g::matrix_to_axis_angle(g::axis_angle_to_matrix(x[0]));
  };
  for (double angle : {1e-4, 0.7, 2.0, M_PI - 0.05}) {
    INFO("angle " << angle);
    CHECK(gradcheck_error(inverse, {axes_with_angle(3, angle, 13)}) <= 1.0);
  }
  // Directly on (slightly non-orthogonal) matrices: each branch is smooth.
  auto direct = [](const std::vector<torch::Tensor>& x) { return g::matrix_to_axis_angle(x[0]); };
  for (double angle : {1e-4, 0.7, 2.5}) {
    INFO("angle " << angle);
    auto r = g::axis_angle_to_matrix(axes_with_angle(3, angle, 17));
    CHECK(gradcheck_error(direct, {r + 1e-4 * torch::randn_like(r)}) <= 1.0);
  }

  auto six = [](const std::vector<torch::Tensor>& x) { return g::rot6d_to_matrix(x[0]); };
  CHECK(gradcheck_error(six, {torch::randn({4, 6}, kF64)}) <= 1.0);
}

TEST_CASE("perspective and weak-perspective projection", "[geometry]") {
  auto p = torch::tensor({{{0.1, -0.2, 2.0}, {0.0, 0.0, 4.0}}}, kF64);  // [1,2,3]
  auto uv = g::perspective_project(p, 300.0, 128.0, 128.0);
  CHECK(max_abs(uv - torch::tensor({{{143.0, 98.0}, {128.0, 128.0}}}, kF64)) < 1e-12);
  auto uv2 = g::perspective_project(p, torch::tensor({{300.0, 600.0}}, kF64),
                                    torch::tensor({{128.0, 100.0}}, kF64));
  CHECK(max_abs(uv2 - torch::tensor({{{143.0, 40.0}, {128.0, 100.0}}}, kF64)) < 1e-12);
  auto uv3 =
      g::perspective_project(p, torch::tensor(300.0, kF64), torch::tensor({128.0, 128.0}, kF64));
  CHECK(max_abs(uv3 - uv) < 1e-12);
  CHECK_THROWS_WITH(g::perspective_project(p, torch::ones({3}, kF64), torch::zeros({2}, kF64)),
                    Catch::Contains("focal"));

  auto cam = torch::tensor({{0.9, 0.1, -0.2}}, kF64);
  auto w = g::weak_perspective_project(p, cam);
  CHECK(max_abs(w - torch::tensor({{{0.18, -0.36}, {0.09, -0.18}}}, kF64)) < 1e-12);
  CHECK_THROWS_WITH(g::weak_perspective_project(p, torch::ones({1, 2}, kF64)),
                    Catch::Contains("cam"));

  auto persp = [](const std::vector<torch::Tensor>& x) {
    return g::perspective_project(x[0], x[1], x[2]);
  };
  auto pts = torch::randn({2, 5, 3}, kF64);
  pts.select(2, 2).abs_().add_(2.0);
  CHECK(gradcheck_error(
            persp, {pts, torch::tensor({300.0, 250.0}, kF64), torch::randn({2, 2}, kF64)}) <= 1.0);
  auto weak = [](const std::vector<torch::Tensor>& x) {
    return g::weak_perspective_project(x[0], x[1]);
  };
  CHECK(gradcheck_error(weak, {pts, torch::randn({2, 3}, kF64)}) <= 1.0);
}

TEST_CASE("the weak-perspective camera made a pinhole one, and its weak-equivalent points",
          "[geometry]") {
  // Independently: a pinhole of focal f and principal point c with the body
  // at depth f/s and offset t − c/s projects p to c + f·(xy + t − c/s)/(z + f/s).
  const auto pts = torch::randn({2, 6, 3}, kF64) * 0.3;
  const auto cam = torch::tensor({{0.9, 0.1, -0.2}, {0.6, -0.05, 0.3}}, kF64);
  const auto f = torch::tensor({2.3, 4.0}, kF64);
  const auto c = torch::tensor({{0.1, -0.05}, {-0.2, 0.0}}, kF64);
  const auto s = cam.narrow(1, 0, 1), t = cam.narrow(1, 1, 2);
  const auto shifted = pts + at::cat({t - c / s, f.unsqueeze(1) / s}, 1).unsqueeze(1);
  const auto want = g::perspective_project(shifted, f, c);
  const auto n = g::pinhole_from_weak_project(pts, cam, f.reciprocal(), c);
  CHECK(max_abs(n - want) < 1e-12);
  // 1/f = 0 is the weak camera; so is any point at the root's depth.
  CHECK(max_abs(g::pinhole_from_weak_project(pts, cam, torch::zeros({2}, kF64), c) -
                g::weak_perspective_project(pts, cam)) < 1e-12);
  auto flat = pts.clone();
  flat.select(2, 2).zero_();
  CHECK(max_abs(g::pinhole_from_weak_project(flat, cam, f.reciprocal(), c) -
                g::weak_perspective_project(flat, cam)) < 1e-12);
  // The weak-equivalent points: the same depth, the pinhole's image.
  const auto q = g::weak_equivalent_points(pts, cam, f.reciprocal(), c);
  CHECK(max_abs(g::weak_perspective_project(q, cam) - n) < 1e-12);
  CHECK(max_abs(q.select(2, 2) - pts.select(2, 2)) < 1e-15);
  CHECK_THROWS_WITH(g::pinhole_from_weak_project(pts, cam, torch::ones({3}, kF64), c),
                    Catch::Contains("inv_focal"));
}

TEST_CASE("rotation_mean: the geodesic midpoint of two, the rotation itself of copies",
          "[geometry][rotation]") {
  const auto a = g::axis_angle_to_matrix(axes_with_angle(16, 0.7, 11));
  const auto rel = axes_with_angle(16, 0.9, 12);  // b = a·R(rel), 0.9 rad apart
  const auto b = a.matmul(g::axis_angle_to_matrix(rel));
  const auto mid = g::rotation_mean(torch::stack({a, b}, 1));
  CHECK(max_abs(mid - a.matmul(g::axis_angle_to_matrix(0.5 * rel))) < 1e-12);
  // Proper rotations.
  CHECK(max_abs(mid.matmul(mid.transpose(-1, -2)) - torch::eye(3, kF64)) < 1e-12);
  CHECK(max_abs(torch::det(mid) - 1.0) < 1e-12);
  // K copies of one rotation average to it.
  CHECK(max_abs(g::rotation_mean(torch::stack({a, a, a}, 1)) - a) < 1e-12);
  CHECK_THROWS(g::rotation_mean(a));  // [B,3,3] lacks the K axis
}
