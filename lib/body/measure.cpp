#include "body/measure.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_map>

#include "core/error.h"

namespace mshape::body {

void TapeOptions::check() const {
  MSHAPE_CHECK(std::isfinite(height_cm) && height_cm >= 0 && height_cm < 1000,
               "height_cm must be in [0, 1000) (0 = no rescaling), got ", height_cm);
  MSHAPE_CHECK(search_steps >= 2 && search_steps <= 1000, "search_steps must be in [2, 1000]",
               ", got ", search_steps);
}

std::vector<std::pair<std::string, double>> TapeMeasurements::named() const {
  return {{"height_cm", height_cm},
          {"chest_cm", chest_cm},
          {"waist_cm", waist_cm},
          {"hips_cm", hips_cm},
          {"biceps_cm", biceps_cm},
          {"forearm_cm", forearm_cm},
          {"thigh_cm", thigh_cm},
          {"biceps_left_cm", biceps_left_cm},
          {"biceps_right_cm", biceps_right_cm},
          {"forearm_left_cm", forearm_left_cm},
          {"forearm_right_cm", forearm_right_cm},
          {"thigh_left_cm", thigh_left_cm},
          {"thigh_right_cm", thigh_right_cm}};
}

namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  }
  void unite(int a, int b) { parent[find(a)] = find(b); }
};

double cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Perimeter of the convex hull of `pts` (Andrew's monotone chain).
double hull_perimeter(std::vector<Eigen::Vector2d> pts) {
  if (pts.size() < 2) return 0;
  std::sort(pts.begin(), pts.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  std::vector<Eigen::Vector2d> h(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && cross2(h[k - 1] - h[k - 2], pts[i] - h[k - 2]) <= 0) --k;
    h[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i-- > 0;) {
    while (k >= t && cross2(h[k - 1] - h[k - 2], pts[i] - h[k - 2]) <= 0) --k;
    h[k++] = pts[i];
  }
  h.resize(k - 1);
  double p = 0;
  for (size_t i = 0; i < h.size(); ++i) p += (h[(i + 1) % h.size()] - h[i]).norm();
  return p;
}

// All loops of the plane cut, in plane coordinates (origin = point).
struct Cut {
  std::vector<Eigen::Vector2d> pts;       // one per crossed edge
  std::vector<std::pair<int, int>> segs;  // oriented (from, to) point indices
  std::vector<int> comp;                  // component root per point
};

Cut cut_mesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::Vector3d& point,
             const Eigen::Vector3d& normal) {
  const Eigen::Vector3d n = normal.normalized();
  // In-plane basis (u, w) with u x w = n.
  Eigen::Vector3d a = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d u = (a - a.dot(n) * n).normalized();
  const Eigen::Vector3d w = n.cross(u);
  const Eigen::VectorXd d = (V.rowwise() - point.transpose()) * n;

  Cut cut;
  std::unordered_map<int64_t, int> edge_point;
  const int64_t nv = V.rows();
  auto point_of = [&](int i, int j) {
    const int64_t key = int64_t(std::min(i, j)) * nv + std::max(i, j);
    auto it = edge_point.find(key);
    if (it != edge_point.end()) return it->second;
    const double t = d(i) / (d(i) - d(j));
    const Eigen::Vector3d p = V.row(i).transpose() + t * (V.row(j) - V.row(i)).transpose() - point;
    cut.pts.emplace_back(p.dot(u), p.dot(w));
    edge_point.emplace(key, int(cut.pts.size()) - 1);
    return int(cut.pts.size()) - 1;
  };
  for (int f = 0; f < F.rows(); ++f) {
    int down = -1, up = -1;  // points where the face's boundary goes + -> - and - -> +
    for (int e = 0; e < 3; ++e) {
      const int i = F(f, e), j = F(f, (e + 1) % 3);
      const bool pi = d(i) >= 0, pj = d(j) >= 0;  // a vertex on the plane counts as +
      if (pi == pj) continue;
      (pi ? down : up) = point_of(i, j);
    }
    // With consistently oriented faces, (down -> up) orients every loop the
    // same way, so the shoelace sum of a component is its signed area.
    if (down >= 0 && up >= 0) cut.segs.emplace_back(down, up);
  }
  UnionFind uf(int(cut.pts.size()));
  for (const auto& s : cut.segs) uf.unite(s.first, s.second);
  cut.comp.resize(cut.pts.size());
  for (size_t i = 0; i < cut.pts.size(); ++i) cut.comp[i] = uf.find(int(i));
  return cut;
}

// Per component: does it enclose `q` (even-odd rule on its segments)?
std::unordered_map<int, int> crossings(const Cut& cut, const Eigen::Vector2d& q) {
  std::unordered_map<int, int> count;
  for (const auto& [i, j] : cut.segs) {
    const auto &p0 = cut.pts[i], &p1 = cut.pts[j];
    if ((p0.y() > q.y()) == (p1.y() > q.y())) continue;
    const double x = p0.x() + (q.y() - p0.y()) / (p1.y() - p0.y()) * (p1.x() - p0.x());
    if (x > q.x()) ++count[cut.comp[i]];
  }
  return count;
}

// The innermost loop enclosing the plane's origin that encloses none of
// `exclude` (3D points, projected onto the plane) and, if max_radius > 0,
// stays within max_radius of the origin.
bool section(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::Vector3d& point,
             const Eigen::Vector3d& normal, const std::vector<Eigen::Vector3d>& exclude,
             CrossSection* out, double max_radius = 0) {
  const Cut cut = cut_mesh(V, F, point, normal);
  if (cut.segs.empty()) return false;
  const auto inside = crossings(cut, Eigen::Vector2d::Zero());
  std::vector<std::unordered_map<int, int>> excluded;
  if (!exclude.empty()) {
    const Eigen::Vector3d n = normal.normalized();
    Eigen::Vector3d a = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d u = (a - a.dot(n) * n).normalized(), w = n.cross(u);
    for (const auto& e : exclude) {
      const Eigen::Vector3d p = e - point;
      excluded.push_back(crossings(cut, {p.dot(u), p.dot(w)}));
    }
  }
  std::unordered_map<int, double> area, length, radius;
  for (size_t i = 0; i < cut.pts.size(); ++i)
    radius[cut.comp[i]] = std::max(radius[cut.comp[i]], cut.pts[i].norm());
  std::unordered_map<int, int> nseg;
  for (const auto& [i, j] : cut.segs) {
    area[cut.comp[i]] += 0.5 * cross2(cut.pts[i], cut.pts[j]);
    length[cut.comp[i]] += (cut.pts[j] - cut.pts[i]).norm();
    ++nseg[cut.comp[i]];
  }
  int best = -1;
  for (const auto& [c, k] : inside) {
    if (k % 2 == 0) continue;
    bool bad = false;
    for (const auto& ex : excluded) {
      auto it = ex.find(c);
      bad = bad || (it != ex.end() && it->second % 2 == 1);
    }
    if (bad || (max_radius > 0 && radius[c] > max_radius)) continue;
    if (best < 0 || std::abs(area[c]) < std::abs(area[best])) best = c;
  }
  if (best < 0) return false;
  std::vector<Eigen::Vector2d> pts;
  for (size_t i = 0; i < cut.pts.size(); ++i)
    if (cut.comp[i] == best) pts.push_back(cut.pts[i]);
  out->hull_perimeter = hull_perimeter(std::move(pts));
  out->loop_length = length[best];
  out->area = std::abs(area[best]);
  out->num_segments = nseg[best];
  return true;
}

Eigen::Vector3d joint(const Eigen::MatrixXd& J, int i) { return J.row(i).transpose(); }

}  // namespace

bool cross_section(const Eigen::MatrixXd& vertices, const Eigen::MatrixXi& faces,
                   const Eigen::Vector3d& point, const Eigen::Vector3d& normal, CrossSection* out) {
  MSHAPE_CHECK(vertices.cols() == 3 && faces.cols() == 3,
               "cross_section: vertices and faces must be [V,3] and [F,3]");
  MSHAPE_CHECK(normal.norm() > 0, "cross_section: normal must be non-zero");
  return section(vertices, faces, point, normal, {}, out);
}

TapeMeasurements tape_measurements(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                                   const Eigen::MatrixXd& J, const TapeOptions& opt) {
  opt.check();
  MSHAPE_CHECK(V.cols() == 3 && V.rows() > 0, "tape: vertices must be [V,3], got [", V.rows(), ",",
               V.cols(), "]");
  MSHAPE_CHECK(F.cols() == 3 && F.rows() > 0, "tape: faces must be [F,3]");
  MSHAPE_CHECK(F.minCoeff() >= 0 && F.maxCoeff() < V.rows(), "tape: face index out of range");
  MSHAPE_CHECK(J.rows() >= 24 && J.cols() == 3, "tape: joints must be [24,3] (SMPL chain), got [",
               J.rows(), ",", J.cols(), "]");
  TapeMeasurements m;
  const double height_m = V.col(1).maxCoeff() - V.col(1).minCoeff();
  MSHAPE_CHECK(height_m > 0, "tape: the mesh has zero height");
  m.mesh_height_cm = 100 * height_m;
  m.scale = opt.height_cm > 0 ? opt.height_cm / m.mesh_height_cm : 1.0;
  m.height_cm = m.mesh_height_cm * m.scale;
  const double to_cm = 100 * m.scale;

  const Eigen::Vector3d hip = 0.5 * (joint(J, 1) + joint(J, 2));
  const Eigen::Vector3d shoulder = 0.5 * (joint(J, 16) + joint(J, 17));
  const double span = shoulder.y() - hip.y();
  MSHAPE_CHECK(span > 0, "tape: shoulders are not above the hips (not a rest-pose SMPL body)");
  // Torso axis: piecewise linear through pelvis, spine1..3 and neck.
  const int axis_ids[] = {0, 3, 6, 9, 12};
  auto axis_at = [&](double y) {
    Eigen::Vector3d p = joint(J, axis_ids[0]);
    if (y <= p.y()) return Eigen::Vector3d(p.x(), y, p.z());
    for (int k = 1; k < 5; ++k) {
      const Eigen::Vector3d a = joint(J, axis_ids[k - 1]), b = joint(J, axis_ids[k]);
      if (y <= b.y() && b.y() > a.y()) {
        const double t = (y - a.y()) / (b.y() - a.y());
        const Eigen::Vector3d q = a + t * (b - a);
        return Eigen::Vector3d(q.x(), y, q.z());
      }
      p = b;
    }
    return Eigen::Vector3d(p.x(), y, p.z());
  };
  const Eigen::Vector3d up = Eigen::Vector3d::UnitY();
  // The arms must never be part of a torso loop, nor the torso (or the other
  // leg) of a limb's: limb loops must stay within 0.35 span of the bone
  // (arm and thigh radii are < 0.2 span even for large bodies; a loop that
  // reaches round the torso or both legs extends > 0.5 span).
  const std::vector<Eigen::Vector3d> elbows = {joint(J, 18), joint(J, 19)};
  const double limb_radius = 0.35 * span;

  auto torso = [&](double lo, double hi, bool want_max, const char* name) {
    double best = want_max ? -1 : std::numeric_limits<double>::infinity();
    const int steps = lo == hi ? 1 : opt.search_steps;
    for (int s = 0; s < steps; ++s) {
      const double f = steps == 1 ? lo : lo + (hi - lo) * s / (steps - 1);
      const double y = hip.y() + f * span;
      CrossSection cs;
      std::vector<Eigen::Vector3d> ex;
      for (const auto& e : elbows) ex.emplace_back(e.x(), y, e.z());
      if (!section(V, F, axis_at(y), up, ex, &cs)) continue;
      best = want_max ? std::max(best, cs.hull_perimeter) : std::min(best, cs.hull_perimeter);
    }
    MSHAPE_CHECK(best >= 0 && std::isfinite(best), "tape: no ", name,
                 " cross-section found around the torso axis (not a rest-pose body?)");
    return best * to_cm;
  };
  m.chest_cm = torso(0.66, 0.66, true, "chest");
  m.waist_cm = torso(0.25, 0.55, false, "waist");
  m.hips_cm = torso(-0.2, 0.15, true, "hips");

  // Limb girth: max over planes normal to the bone a -> b.
  auto limb = [&](int a, int b, double t0, double t1, const std::vector<Eigen::Vector3d>& exclude,
                  const char* name) {
    const Eigen::Vector3d pa = joint(J, a), pb = joint(J, b);
    const Eigen::Vector3d dir = pb - pa;
    MSHAPE_CHECK(dir.norm() > 0, "tape: ", name, " bone has zero length");
    double best = -1;
    for (int s = 0; s < opt.search_steps; ++s) {
      const double t = t0 + (t1 - t0) * s / (opt.search_steps - 1);
      CrossSection cs;
      if (section(V, F, pa + t * dir, dir, exclude, &cs, limb_radius))
        best = std::max(best, cs.hull_perimeter);
    }
    MSHAPE_CHECK(best >= 0, "tape: no ", name, " cross-section found (not a rest-pose body?)");
    return best * to_cm;
  };
  m.biceps_left_cm = limb(16, 18, 0.3, 0.7, {}, "left biceps");
  m.biceps_right_cm = limb(17, 19, 0.3, 0.7, {}, "right biceps");
  m.forearm_left_cm = limb(18, 20, 0.1, 0.5, {}, "left forearm");
  m.forearm_right_cm = limb(19, 21, 0.1, 0.5, {}, "right forearm");
  // The other thigh's axis point excludes loops that span both legs (above the crotch).
  auto thigh = [&](int a, int b, int oa, int ob, const char* name) {
    std::vector<Eigen::Vector3d> ex = {joint(J, 0)};
    for (int s = 0; s <= 4; ++s) {
      const double t = 0.25 + 0.25 * s / 4;
      ex.push_back(joint(J, oa) + t * (joint(J, ob) - joint(J, oa)));
    }
    return limb(a, b, 0.25, 0.5, ex, name);
  };
  m.thigh_left_cm = thigh(1, 4, 2, 5, "left thigh");
  m.thigh_right_cm = thigh(2, 5, 1, 4, "right thigh");
  m.biceps_cm = 0.5 * (m.biceps_left_cm + m.biceps_right_cm);
  m.forearm_cm = 0.5 * (m.forearm_left_cm + m.forearm_right_cm);
  m.thigh_cm = 0.5 * (m.thigh_left_cm + m.thigh_right_cm);
  return m;
}

}  // namespace mshape::body
