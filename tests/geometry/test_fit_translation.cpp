#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <vector>

#include "geometry/fit_translation.h"

namespace g = mshape::geometry;

namespace {

// 17 joints of a 1.7 m tall figure, centred near the origin.
std::vector<float> figure_joints() {
  std::vector<float> j;
  for (int k = 0; k < 17; ++k) {
    j.push_back(0.3f * std::sin(1.7f * k));
    j.push_back(-0.85f + 0.1f * k);
    j.push_back(0.1f * std::cos(2.3f * k));
  }
  return j;
}

// Pinhole projection of joints + t onto a crop with principal point c.
std::vector<float> project(const std::vector<float>& j, const std::array<double, 3>& t, double f,
                           double c) {
  std::vector<float> uv;
  for (size_t k = 0; k < j.size() / 3; ++k) {
    const double z = j[3 * k + 2] + t[2];
    uv.push_back(float(f * (j[3 * k] + t[0]) / z + c));
    uv.push_back(float(f * (j[3 * k + 1] + t[1]) / z + c));
  }
  return uv;
}

}  // namespace

TEST_CASE("fit_translation recovers the translation of projected joints", "[geometry]") {
  const auto j = figure_joints();
  const double f = 5000.0 * 64 / 224.0, c = 32.0;
  const std::array<double, 3> t{0.05, -0.1, 9.0};
  const auto uv = project(j, t, f, c);
  std::vector<uint8_t> use(17, 1);
  const auto got = g::fit_translation(j.data(), uv.data(), use.data(), 17, f, c, 64);
  for (int a = 0; a < 3; ++a) CHECK(got[size_t(a)] == Approx(t[size_t(a)]).margin(2e-3));
  // Joints left out do not pull: a wild uv on an unused joint changes nothing.
  auto uv2 = uv;
  uv2[0] = 1e4f;
  use[0] = 0;
  const auto got2 = g::fit_translation(j.data(), uv2.data(), use.data(), 17, f, c, 64);
  for (int a = 0; a < 3; ++a) CHECK(got2[size_t(a)] == Approx(t[size_t(a)]).margin(2e-3));
}

TEST_CASE("fit_translation falls back to the centred body at a framing depth", "[geometry]") {
  const auto j = figure_joints();
  const double f = 1000.0;
  std::vector<float> uv(34, 0.f);
  std::vector<uint8_t> use(17, 0);
  use[3] = use[5] = 1;  // two joints: too few to fit
  const auto got = g::fit_translation(j.data(), uv.data(), use.data(), 17, f, 32.0, 64);
  double mx = 0, my = 0, lo = 1e9, hi = -1e9;
  for (int k = 0; k < 17; ++k) {
    mx += j[3 * k] / 17.0;
    my += j[3 * k + 1] / 17.0;
    lo = std::min(lo, double(j[3 * k + 1]));
    hi = std::max(hi, double(j[3 * k + 1]));
  }
  CHECK(got[0] == Approx(-mx));
  CHECK(got[1] == Approx(-my));
  CHECK(got[2] == Approx(f * (hi - lo) / (0.8 * 64)));  // the height fills 80 % of the crop
}
