#include "bodybuild/open_model_shape.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace mshape::body::open_detail {

namespace {
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
Vec3 mirror(const Vec3& p) { return Vec3(-p.x(), p.y(), p.z()); }
}  // namespace

// ---------------------------------------------------------------------------
// Template skeleton (stature ~1.70 m, SMPL rest frame: y up, facing +z, sole
// at y = -1.15, top of head at y = 0.55 as in SMPL's neutral template).
// Heights follow Drillis & Contini's fractions of stature (Winter's table),
// nudged toward SMPL's own rest joints; left = +x.

Skeleton template_skeleton() {
  Skeleton s;
  auto& j = s.joint;
  j[0] = {0.0, -0.22, 0.0};        // pelvis
  j[1] = {0.085, -0.29, 0.0};      // hip joint centres, ~0.53 H above the sole
  j[3] = {0.0, -0.11, -0.01};      // spine1 (L3)
  j[4] = {0.10, -0.665, 0.005};    // knee, 0.285 H
  j[6] = {0.0, 0.015, -0.012};     // spine2
  j[7] = {0.11, -1.075, -0.035};   // ankle, 0.044 H
  j[9] = {0.0, 0.08, -0.008};      // spine3
  j[10] = {0.12, -1.125, 0.095};   // ball of the foot
  j[12] = {0.0, 0.275, -0.022};    // neck (C7/T1)
  j[13] = {0.07, 0.195, -0.015};   // collar (sternoclavicular region)
  j[15] = {0.0, 0.375, 0.01};      // head (atlanto-occipital)
  j[16] = {0.175, 0.225, -0.02};   // shoulder (glenohumeral), ~0.03 below acromion
  j[18] = {0.44, 0.225, -0.025};   // elbow: upper arm 0.265 (SMPL-like)
  j[20] = {0.685, 0.225, -0.025};  // wrist: forearm 0.245
  j[22] = {0.77, 0.225, -0.025};   // hand (knuckles)
  for (int l : {1, 4, 7, 10, 13, 16, 18, 20, 22}) j[l + 1] = mirror(j[l]);
  s.head_top = {0.0, 0.553, -0.005};
  s.finger_tip_l = {0.875, 0.222, -0.022};
  s.toe_tip_l = {0.125, -1.135, 0.185};
  return s;
}

// End point of each part's bone (part j = the region moved by joint j).
Vec3 bone_end(const Skeleton& s, int j) {
  const auto& J = s.joint;
  switch (j) {
    case 0:
      return J[3];
    case 3:
      return J[6];
    case 6:
      return J[9];
    case 9:
      return J[12];
    case 12:
      return J[15];
    case 15:
      return s.head_top;
    case 10:
      return s.toe_tip_l;
    case 11:
      return mirror(s.toe_tip_l);
    case 22:
      return s.finger_tip_l;
    case 23:
      return mirror(s.finger_tip_l);
    default:
      break;
  }
  // Single-child joints: the child.
  for (int c = 0; c < kJoints; ++c)
    if (kSmplParents[c] == j) return J[c];
  assert(false);
  return J[j];
}

// e1/e2 from the world axes least aligned with the bone (Gram-Schmidt):
// vertical bones get (x, z), arms (y, z), feet (x, y).
Frame bone_frame(const Vec3& dir) {
  Frame f;
  f.d = dir.normalized();
  const Vec3 ax[3] = {Vec3::UnitX(), Vec3::UnitY(), Vec3::UnitZ()};
  int dom = 0;
  for (int k = 1; k < 3; ++k)
    if (std::abs(f.d[k]) > std::abs(f.d[dom])) dom = k;
  const int a1 = dom == 0 ? 1 : 0;
  const int a2 = dom == 2 ? 1 : 2;
  f.e1 = (ax[a1] - ax[a1].dot(f.d) * f.d).normalized();
  f.e2 = ax[a2] - ax[a2].dot(f.d) * f.d - ax[a2].dot(f.e1) * f.e1;
  f.e2.normalize();
  return f;
}

namespace {

// ---------------------------------------------------------------------------
// Shape primitives: approximate signed distances (negative inside).

// Ellipsoid distance estimate k0 (k0 - 1) / k1 (exact on the surface, good
// near it) for local coordinates q and radii r.
double ellipsoid_sdf(const Vec3& q, const Vec3& r) {
  const double k0 = q.cwiseQuotient(r).norm();
  const double k1 = q.cwiseQuotient(r.cwiseProduct(r)).norm();
  if (k1 < 1e-12) return -r.minCoeff();
  return k0 * (k0 - 1.0) / k1;
}

// Tapered tube from a to b with elliptical sections; radii (e1+, e1-, e2+,
// e2-) keyframed along t in [0,1] (cubic Hermite), ellipsoidal end caps.
struct Tube {
  Vec3 a, b;
  Frame fr;
  double len = 0;
  std::vector<double> kt;
  std::vector<Vec4> kr;
  double cap0 = 0, cap1 = 0;

  Tube() = default;
  Tube(const Vec3& a_, const Vec3& b_, std::vector<double> t, std::vector<Vec4> r, double c0 = -1,
       double c1 = -1)
      : a(a_),
        b(b_),
        fr(bone_frame(b_ - a_)),
        len((b_ - a_).norm()),
        kt(std::move(t)),
        kr(std::move(r)) {
    cap0 = c0 > 0 ? c0 : kr.front().minCoeff();
    cap1 = c1 > 0 ? c1 : kr.back().minCoeff();
  }
  Vec4 radii(double t) const {
    const int n = static_cast<int>(kt.size());
    if (n == 1 || t <= kt[0]) return kr[0];
    if (t >= kt[n - 1]) return kr[n - 1];
    int i = 0;
    while (kt[i + 1] < t) ++i;
    auto slope = [&](int k) -> Vec4 {
      if (k == 0) return (kr[1] - kr[0]) / (kt[1] - kt[0]);
      if (k == n - 1) return (kr[n - 1] - kr[n - 2]) / (kt[n - 1] - kt[n - 2]);
      return (kr[k + 1] - kr[k - 1]) / (kt[k + 1] - kt[k - 1]);
    };
    const double h = kt[i + 1] - kt[i], s = (t - kt[i]) / h;
    const double h00 = 2 * s * s * s - 3 * s * s + 1, h10 = s * s * s - 2 * s * s + s;
    const double h01 = -2 * s * s * s + 3 * s * s, h11 = s * s * s - s * s;
    return h00 * kr[i] + h10 * h * slope(i) + h01 * kr[i + 1] + h11 * h * slope(i + 1);
  }
  double sdf(const Vec3& p) const {
    const Vec3 v = p - a;
    const double s = v.dot(fr.d);
    const double tc = std::clamp(s / len, 0.0, 1.0);
    const Vec4 r = radii(tc);
    const double u = v.dot(fr.e1), w = v.dot(fr.e2), along = s - tc * len;
    const Vec3 q(u, w, along);
    const Vec3 rr(u >= 0 ? r[0] : r[1], w >= 0 ? r[2] : r[3], along < 0 ? cap0 : cap1);
    return ellipsoid_sdf(q, rr);
  }
};

struct Ellipsoid {
  Vec3 c, r;
  double sdf(const Vec3& p) const { return ellipsoid_sdf(p - c, r); }
};

// Polynomial smooth minimum (blend radius k, metres).
double smin(double a, double b, double k) {
  const double h = std::max(k - std::abs(a - b), 0.0) / k;
  return std::min(a, b) - h * h * k * 0.25;
}

Vec4 sym(double r1, double r2) { return Vec4(r1, r1, r2, r2); }

}  // namespace

// The body as primitives, each owned by one SMPL part.
struct BodyShape::Impl {
  Skeleton sk;
  Tube torso, neck;
  Ellipsoid cranium, jaw, nose;
  std::array<Ellipsoid, 2> ear, deltoid;
  std::array<Tube, 2> trapezius, upper_arm, forearm, palm, fingers, thumb, thigh, shank, foot;

  explicit Impl(const Skeleton& s) : sk(s) {
    const auto& J = s.joint;
    // Torso: one tube along y; radii (x, x, z front, z back) from ANSUR-like
    // girths of a 1.70 m neutral body (hips ~1.0 m, waist ~0.85 m, chest
    // ~0.98 m around).
    const double y0 = -0.40, y1 = 0.31;
    std::vector<std::pair<double, Vec4>> prof = {
        {-0.40, Vec4(0.07, 0.07, 0.05, 0.06)},     {-0.36, Vec4(0.128, 0.128, 0.075, 0.10)},
        {-0.30, Vec4(0.170, 0.170, 0.09, 0.122)},  {-0.22, Vec4(0.160, 0.160, 0.095, 0.105)},
        {-0.12, Vec4(0.133, 0.133, 0.100, 0.085)}, {0.00, Vec4(0.142, 0.142, 0.108, 0.090)},
        {0.08, Vec4(0.158, 0.158, 0.125, 0.098)},  {0.17, Vec4(0.163, 0.163, 0.108, 0.098)},
        {0.23, Vec4(0.140, 0.140, 0.078, 0.085)},  {0.28, Vec4(0.095, 0.095, 0.058, 0.068)},
        {0.31, Vec4(0.06, 0.06, 0.045, 0.055)}};
    std::vector<double> t;
    std::vector<Vec4> r;
    for (const auto& [y, rad] : prof) {
      t.push_back((y - y0) / (y1 - y0));
      r.push_back(rad);
    }
    torso = Tube(Vec3(0, y0, 0), Vec3(0, y1, 0), t, r, 0.03, 0.03);
    neck = Tube(Vec3(0, 0.25, -0.028), Vec3(0, 0.40, -0.008), {0, 1},
                {sym(0.055, 0.058), sym(0.05, 0.055)});
    cranium = {Vec3(0, 0.455, -0.008), Vec3(0.077, 0.098, 0.099)};
    jaw = {Vec3(0, 0.392, 0.033), Vec3(0.056, 0.062, 0.062)};
    nose = {Vec3(0, 0.43, 0.097), Vec3(0.012, 0.024, 0.02)};
    for (int side = 0; side < 2; ++side) {
      const double sx = side == 0 ? 1.0 : -1.0;
      auto X = [&](const Vec3& p) { return side == 0 ? p : mirror(p); };
      const int L = side;  // joint index offset: left joints are odd/even per SMPL
      ear[side] = {X(Vec3(0.077, 0.44, -0.012)), Vec3(0.014, 0.03, 0.018)};
      deltoid[side] = {X(Vec3(0.178, 0.232, -0.02)), Vec3(0.068, 0.056, 0.06)};
      trapezius[side] = Tube(X(Vec3(0.03, 0.255, -0.035)), X(Vec3(0.16, 0.245, -0.025)), {0, 1},
                             {sym(0.045, 0.055), sym(0.04, 0.05)});
      const Vec3 sh = J[16 + L], el = J[18 + L], wr = J[20 + L], hd = J[22 + L];
      upper_arm[side] = Tube(X(Vec3(0.12, 0.225, -0.02)), el, {0, 0.4, 1},
                             {sym(0.052, 0.055), sym(0.047, 0.05), sym(0.038, 0.041)});
      (void)sh;
      forearm[side] =
          Tube(el, wr, {0, 0.25, 1}, {sym(0.038, 0.042), sym(0.040, 0.046), sym(0.021, 0.03)});
      palm[side] =
          Tube(wr + Vec3(sx * -0.005, 0, 0), hd, {0, 1}, {sym(0.018, 0.033), sym(0.016, 0.042)});
      fingers[side] =
          Tube(hd, X(s.finger_tip_l), {0, 1}, {sym(0.014, 0.041), sym(0.0105, 0.034)}, -1, 0.012);
      thumb[side] = Tube(X(Vec3(0.70, 0.213, 0.005)), X(Vec3(0.775, 0.208, 0.062)), {0, 1},
                         {sym(0.0125, 0.0125), sym(0.0105, 0.0105)});
      const Vec3 kn = J[4 + L], an = J[7 + L];
      thigh[side] = Tube(X(Vec3(0.092, -0.27, 0.0)), kn, {0, 0.2, 0.6, 1},
                         {sym(0.085, 0.09), sym(0.08, 0.086), sym(0.066, 0.07), sym(0.051, 0.056)});
      // Calf bulge behind (e2- is -z for a downward bone: e2 is +z there).
      shank[side] = Tube(kn, an, {0, 0.3, 0.75, 1},
                         {Vec4(0.05, 0.05, 0.054, 0.054), Vec4(0.053, 0.053, 0.045, 0.066),
                          Vec4(0.036, 0.036, 0.038, 0.042), Vec4(0.032, 0.032, 0.034, 0.036)});
      foot[side] = Tube(
          X(Vec3(0.108, -1.113, -0.068)), X(Vec3(0.123, -1.118, 0.148)), {0, 0.45, 0.75, 1},
          {sym(0.035, 0.04), sym(0.041, 0.036), sym(0.046, 0.03), sym(0.041, 0.024)}, 0.03, 0.035);
    }
  }

  // Primitive distances in a fixed order; owner part of each (torso and foot
  // owners are refined by position in owner()).
  static constexpr int kNumPrims = 8 + 2 * 12;
  void distances(const Vec3& p, double* d) const {
    int i = 0;
    d[i++] = torso.sdf(p);
    d[i++] = neck.sdf(p);
    d[i++] = cranium.sdf(p);
    d[i++] = jaw.sdf(p);
    d[i++] = nose.sdf(p);
    d[i++] = ear[0].sdf(p);
    d[i++] = ear[1].sdf(p);
    d[i++] = std::numeric_limits<double>::infinity();  // padding slot
    for (int s = 0; s < 2; ++s) {
      d[i++] = deltoid[s].sdf(p);
      d[i++] = trapezius[s].sdf(p);
      d[i++] = upper_arm[s].sdf(p);
      d[i++] = forearm[s].sdf(p);
      d[i++] = palm[s].sdf(p);
      d[i++] = fingers[s].sdf(p);
      d[i++] = thumb[s].sdf(p);
      d[i++] = thigh[s].sdf(p);
      d[i++] = shank[s].sdf(p);
      d[i++] = std::max(foot[s].sdf(p), kSoleY - p.y());
      d[i++] = std::numeric_limits<double>::infinity();
      d[i++] = std::numeric_limits<double>::infinity();
    }
  }
  double field(const Vec3& p) const {
    double d[kNumPrims];
    distances(p, d);
    double head = smin(smin(d[2], d[3], 0.045), d[4], 0.012);
    head = smin(smin(head, d[5], 0.012), d[6], 0.012);
    double body = d[0];
    for (int s = 0; s < 2; ++s) body = smin(body, d[8 + 12 * s + 1], 0.05);  // trapezius
    body = smin(body, d[1], 0.05);                                           // neck
    body = smin(body, head, 0.03);
    for (int s = 0; s < 2; ++s) {
      const double* q = d + 8 + 12 * s;
      double leg = smin(q[7], q[8], 0.04);
      leg = smin(leg, q[9], 0.035);
      leg = std::max(leg, kSoleY - p.y());
      body = smin(body, leg, 0.04);
    }
    for (int s = 0; s < 2; ++s) {
      const double* q = d + 8 + 12 * s;
      double arm = smin(q[0], q[2], 0.04);
      arm = smin(arm, q[3], 0.03);
      double hand = smin(q[4], q[5], 0.02);
      hand = smin(hand, q[6], 0.012);
      arm = smin(arm, hand, 0.02);
      body = smin(body, arm, 0.025);
    }
    return body;
  }
  // SMPL part owning surface point p: the primitive nearest to it.
  int owner(const Vec3& p) const {
    double d[kNumPrims];
    distances(p, d);
    const int best = static_cast<int>(std::min_element(d, d + kNumPrims) - d);
    const auto& J = sk.joint;
    if (best == 0) {  // torso: by height between the spine joints
      if (p.y() < J[3].y()) return 0;
      if (p.y() < J[6].y()) return 3;
      if (p.y() < J[9].y()) return 6;
      return 9;
    }
    if (best == 1) return 12;
    if (best < 8) return 15;
    const int s = (best - 8) / 12, k = (best - 8) % 12;
    static const int kLeft[10] = {16, 13, 16, 18, 20, 22, 20, 1, 4, 7};
    int part = kLeft[k];
    if (k == 9 && p.z() > J[10].z()) part = 10;  // toes
    return part + s;
  }
};

BodyShape::BodyShape(const Skeleton& s) : impl_(std::make_unique<Impl>(s)) {}
BodyShape::~BodyShape() = default;
double BodyShape::field(const Vec3& p) const { return impl_->field(p); }
int BodyShape::owner(const Vec3& p) const { return impl_->owner(p); }
Vec3 BodyShape::gradient(const Vec3& p, double h) const {
  Vec3 g;
  for (int k = 0; k < 3; ++k) {
    Vec3 a = p, b = p;
    a[k] += h;
    b[k] -= h;
    g[k] = (impl_->field(a) - impl_->field(b)) / (2 * h);
  }
  return g;
}

}  // namespace mshape::body::open_detail
