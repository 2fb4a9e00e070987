// Tape measurements: known answers on analytic meshes (prisms), scale
// invariance under --height-cm, plausible values on the open body model.
#include <catch2/catch.hpp>

#include <cmath>

#include "body/measure.h"
#include "bodybuild/open_model.h"
#include "core/error.h"

namespace {

using mshape::body::CrossSection;

// Closed prism along y from y0 to y1 whose section is the polygon `base`
// (x, z), counter-clockwise seen from +y; faces outward.
void add_prism(Eigen::MatrixXd& V, Eigen::MatrixXi& F, const std::vector<Eigen::Vector2d>& base,
               double y0, double y1, double cx = 0, double cz = 0) {
  const int n = int(base.size()), off = int(V.rows()), foff = int(F.rows());
  V.conservativeResize(off + 2 * n + 2, 3);
  for (int i = 0; i < n; ++i) {
    V.row(off + i) << cx + base[i].x(), y0, cz + base[i].y();
    V.row(off + n + i) << cx + base[i].x(), y1, cz + base[i].y();
  }
  V.row(off + 2 * n) << cx, y0, cz;
  V.row(off + 2 * n + 1) << cx, y1, cz;
  F.conservativeResize(foff + 4 * n, 3);
  int f = foff;
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    // base (x,z) counter-clockwise seen from +y is clockwise in (x, z) maths
    // orientation; outward side faces and caps:
    F.row(f++) << off + i, off + n + i, off + j;
    F.row(f++) << off + j, off + n + i, off + n + j;
    F.row(f++) << off + 2 * n, off + i, off + j;              // bottom, facing -y
    F.row(f++) << off + 2 * n + 1, off + n + j, off + n + i;  // top, facing +y
  }
}

std::vector<Eigen::Vector2d> regular_polygon(int n, double r) {
  std::vector<Eigen::Vector2d> p;
  for (int i = 0; i < n; ++i) {
    const double a = -2 * M_PI * i / n;
    p.emplace_back(r * std::cos(a), r * std::sin(a));
  }
  return p;
}

}  // namespace

TEST_CASE("cross-section of a prism has the polygon's perimeter and area", "[measure]") {
  Eigen::MatrixXd V(0, 3);
  Eigen::MatrixXi F(0, 3);
  const int n = 64;
  const double r = 0.15;
  add_prism(V, F, regular_polygon(n, r), -1, 1);
  const double perimeter = 2 * n * r * std::sin(M_PI / n);
  const double area = 0.5 * n * r * r * std::sin(2 * M_PI / n);
  for (double y : {-0.5, 0.0, 0.73}) {
    CrossSection cs;
    REQUIRE(mshape::body::cross_section(V, F, {0.01, y, -0.02}, {0, 1, 0}, &cs));
    CHECK(cs.hull_perimeter == Approx(perimeter).epsilon(1e-9));
    CHECK(cs.loop_length == Approx(perimeter).epsilon(1e-9));
    CHECK(cs.area == Approx(area).epsilon(1e-9));
    CHECK(cs.num_segments == 2 * n);  // two side triangles per polygon edge
  }
  // A tilted plane through the axis cuts an ellipse-like polygon: longer than the
  // straight cut, and the hull still equals the loop (convex).
  CrossSection tilted;
  REQUIRE(mshape::body::cross_section(V, F, {0, 0, 0}, {0, 1, 0.3}, &tilted));
  CHECK(tilted.hull_perimeter > perimeter);
  CHECK(tilted.hull_perimeter == Approx(tilted.loop_length).epsilon(1e-9));
  // Outside the prism or beyond its ends: no loop encloses the point.
  CrossSection none;
  CHECK_FALSE(mshape::body::cross_section(V, F, {0.5, 0, 0}, {0, 1, 0}, &none));
  CHECK_FALSE(mshape::body::cross_section(V, F, {0, 2, 0}, {0, 1, 0}, &none));
}

TEST_CASE("cross-section picks the loop around the point and spans concavities", "[measure]") {
  Eigen::MatrixXd V(0, 3);
  Eigen::MatrixXi F(0, 3);
  add_prism(V, F, regular_polygon(32, 0.1), -1, 1, 0, 0);
  add_prism(V, F, regular_polygon(32, 0.05), -1, 1, 0.5, 0);  // a second, thinner "limb"
  CrossSection a, b;
  REQUIRE(mshape::body::cross_section(V, F, {0, 0, 0}, {0, 1, 0}, &a));
  REQUIRE(mshape::body::cross_section(V, F, {0.5, 0, 0}, {0, 1, 0}, &b));
  CHECK(a.hull_perimeter == Approx(2 * 32 * 0.1 * std::sin(M_PI / 32)));
  CHECK(b.hull_perimeter == Approx(2 * 32 * 0.05 * std::sin(M_PI / 32)));

  // An L-shaped (concave) section: the tape spans the notch (hull), the cut
  // follows it.
  Eigen::MatrixXd L(0, 3);
  Eigen::MatrixXi LF(0, 3);
  // Counter-clockwise seen from +y means clockwise in the (x, z) plane.
  std::vector<Eigen::Vector2d> shape = {{0, 0},     {0, 0.2},   {0.2, 0.2},
                                        {0.2, 0.1}, {0.1, 0.1}, {0.1, 0}};
  add_prism(L, LF, shape, 0, 1, 0, 0);
  CrossSection l;
  REQUIRE(mshape::body::cross_section(L, LF, {0.05, 0.5, 0.05}, {0, 1, 0}, &l));
  CHECK(l.loop_length == Approx(0.8));
  CHECK(l.hull_perimeter == Approx(0.6 + std::sqrt(0.02)));
  CHECK(l.area == Approx(0.03));
}

TEST_CASE("tape measurements of the open body model are plausible and scale with height",
          "[measure]") {
  static const auto model = mshape::body::build_open_body_model();
  const Eigen::MatrixXd V = model.v_template;
  const Eigen::MatrixXd J = model.J_regressor * V;
  const auto m = mshape::body::tape_measurements(V, model.faces, J);
  INFO("height " << m.height_cm << " chest " << m.chest_cm << " waist " << m.waist_cm << " hips "
                 << m.hips_cm << " biceps " << m.biceps_cm << " forearm " << m.forearm_cm
                 << " thigh " << m.thigh_cm);
  CHECK(m.scale == 1.0);
  CHECK(m.height_cm == Approx(100 * mshape::body::stature(V)));
  // Adult ranges (ANSUR II means in design/open-body-model.md, generously widened).
  CHECK(m.chest_cm > 75);
  CHECK(m.chest_cm < 125);
  CHECK(m.waist_cm > 60);
  CHECK(m.waist_cm < 115);
  CHECK(m.waist_cm < m.chest_cm);
  CHECK(m.waist_cm < m.hips_cm);
  CHECK(m.hips_cm > 80);
  CHECK(m.hips_cm < 125);
  CHECK(m.biceps_cm > 20);
  CHECK(m.biceps_cm < 42);
  CHECK(m.forearm_cm > 17);
  CHECK(m.forearm_cm < 35);
  CHECK(m.forearm_cm < m.biceps_cm);
  CHECK(m.thigh_cm > 40);
  CHECK(m.thigh_cm < 75);
  CHECK(m.biceps_left_cm == Approx(m.biceps_right_cm).epsilon(0.05));
  CHECK(m.thigh_left_cm == Approx(m.thigh_right_cm).epsilon(0.05));

  // Scale invariance: a twice as large mesh measured at a given height gives the
  // same numbers as the original measured at that height.
  mshape::body::TapeOptions opt;
  opt.height_cm = 180;
  const auto a = mshape::body::tape_measurements(V, model.faces, J, opt);
  const auto b = mshape::body::tape_measurements(2.0 * V, model.faces, 2.0 * J, opt);
  CHECK(a.height_cm == Approx(180));
  CHECK(a.scale == Approx(180 / m.height_cm));
  const auto na = a.named(), nb = b.named(), nm = m.named();
  REQUIRE(na.size() == nb.size());
  for (size_t i = 0; i < na.size(); ++i) {
    INFO(na[i].first);
    CHECK(na[i].second == Approx(nb[i].second).epsilon(1e-9));
    CHECK(na[i].second == Approx(nm[i].second * a.scale).epsilon(1e-9));
  }

  // A larger body (beta1 = +2: taller and wider) has larger girths.
  Eigen::VectorXd beta = Eigen::VectorXd::Zero(10);
  beta(0) = 2;
  const Eigen::MatrixXd V2 = model.shaped_vertices(beta);
  const auto big = mshape::body::tape_measurements(V2, model.faces, model.J_regressor * V2);
  CHECK(big.height_cm > m.height_cm);
  CHECK(big.chest_cm > m.chest_cm);
  CHECK(big.thigh_cm > m.thigh_cm);
}

TEST_CASE("tape measurements reject bad inputs with one-line errors", "[measure]") {
  Eigen::MatrixXd V(0, 3);
  Eigen::MatrixXi F(0, 3);
  add_prism(V, F, regular_polygon(16, 0.1), -1, 1);
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(24, 3);
  CHECK_THROWS_AS(mshape::body::tape_measurements(V, F, J.topRows(10)), mshape::Error);
  // Not a body: shoulders not above the hips.
  CHECK_THROWS_WITH(mshape::body::tape_measurements(V, F, J),
                    Catch::Contains("shoulders are not above the hips"));
  mshape::body::TapeOptions bad;
  bad.height_cm = -1;
  CHECK_THROWS_AS(bad.check(), mshape::Error);
}
