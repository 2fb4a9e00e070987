#include "testing/figure_model.h"

#include "core/torch_api.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "testing/random_model.h"
#include "core/error.h"
#include "core/random.h"

namespace mshape::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

// SMPL-like neutral T-pose joints (metres, y up, facing +z, left at +x).
const double kJoints[24][3] = {
    {0.0, -0.22, 0.02},    {0.07, -0.31, 0.01},  {-0.07, -0.31, 0.01}, {0.0, -0.11, -0.01},
    {0.10, -0.70, 0.01},   {-0.10, -0.70, 0.01}, {0.0, 0.03, 0.0},     {0.09, -1.10, -0.03},
    {-0.09, -1.10, -0.03}, {0.0, 0.09, 0.02},    {0.11, -1.16, 0.09},  {-0.11, -1.16, 0.09},
    {0.0, 0.29, -0.02},    {0.08, 0.20, -0.01},  {-0.08, 0.20, -0.01}, {0.0, 0.36, 0.03},
    {0.18, 0.23, -0.02},   {-0.18, 0.23, -0.02}, {0.44, 0.22, -0.04},  {-0.44, 0.22, -0.04},
    {0.70, 0.22, -0.04},   {-0.70, 0.22, -0.04}, {0.79, 0.21, -0.05},  {-0.79, 0.21, -0.05}};

struct Segment {
  int a, b;         // joints at the ends (b < 0: `end` gives the far end)
  double end[3];    // used when b < 0
  int bone;         // skinning joint
  double r0x, r0z;  // half-axes at a (x: across the body, z: front-back)
  double r1x, r1z;  // half-axes at b
  int group;        // regional shape direction (2..9)
};

// 21 capsules. Arm and foot cross-sections use "x" as the horizontal axis
// perpendicular to the bone.
const Segment kSegments[] = {
    {0, 3, {}, 0, 0.16, 0.11, 0.15, 0.10, 2},                    // pelvis → spine1
    {1, 2, {}, 0, 0.09, 0.09, 0.09, 0.09, 2},                    // across the hips
    {3, 6, {}, 3, 0.15, 0.10, 0.15, 0.10, 3},                    // belly
    {6, 9, {}, 6, 0.15, 0.10, 0.16, 0.11, 3},                    // lower chest
    {9, 12, {}, 9, 0.16, 0.11, 0.12, 0.08, 3},                   // chest → neck
    {12, 15, {}, 12, 0.055, 0.055, 0.055, 0.055, 4},             // neck
    {15, -1, {0.0, 0.56, 0.03}, 15, 0.09, 0.10, 0.07, 0.08, 4},  // head
    {1, 4, {}, 1, 0.085, 0.085, 0.060, 0.060, 5},                // L thigh
    {2, 5, {}, 2, 0.085, 0.085, 0.060, 0.060, 5},                // R thigh
    {4, 7, {}, 4, 0.055, 0.055, 0.040, 0.040, 6},                // L shank
    {5, 8, {}, 5, 0.055, 0.055, 0.040, 0.040, 6},                // R shank
    {7, 10, {}, 7, 0.040, 0.030, 0.040, 0.025, 6},               // L foot (ankle → toes joint)
    {8, 11, {}, 8, 0.040, 0.030, 0.040, 0.025, 6},               // R foot
    {13, 16, {}, 13, 0.060, 0.060, 0.055, 0.055, 7},             // L collar
    {14, 17, {}, 14, 0.060, 0.060, 0.055, 0.055, 7},             // R collar
    {16, 18, {}, 16, 0.050, 0.050, 0.040, 0.040, 8},             // L upper arm
    {17, 19, {}, 17, 0.050, 0.050, 0.040, 0.040, 8},             // R upper arm
    {18, 20, {}, 18, 0.040, 0.040, 0.030, 0.030, 9},             // L forearm
    {19, 21, {}, 19, 0.040, 0.040, 0.030, 0.030, 9},             // R forearm
    {20, 22, {}, 20, 0.020, 0.045, 0.015, 0.040, 9},             // L hand (wrist → hand joint)
    {21, 23, {}, 21, 0.020, 0.045, 0.015, 0.040, 9},             // R hand
};
constexpr int kNumSegments = int(sizeof(kSegments) / sizeof(kSegments[0]));
constexpr int kAround = 16;  // vertices per ring

struct V3 {
  double x, y, z;
};
V3 sub(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
V3 add(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
V3 mul(V3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
V3 cross(V3 a, V3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
V3 normalise(V3 a) { return mul(a, 1.0 / std::sqrt(dot(a, a))); }

}  // namespace

body::BodyModelData make_figure_model(const FigureModelOptions& o) {
  MSHAPE_CHECK(o.num_vertices >= 1100, "make_figure_model: num_vertices must be >= 1100, got ",
               o.num_vertices);
  MSHAPE_CHECK(o.num_betas >= 2, "make_figure_model: num_betas must be >= 2");
  const int64_t V = o.num_vertices;

  // Rings per segment proportional to its length (with caps), summing to
  // what the vertex budget allows (2 poles per segment).
  std::vector<double> lengths(kNumSegments);
  double total = 0;
  for (int s = 0; s < kNumSegments; ++s) {
    const Segment& g = kSegments[s];
    V3 a{kJoints[g.a][0], kJoints[g.a][1], kJoints[g.a][2]};
    V3 b = g.b >= 0 ? V3{kJoints[g.b][0], kJoints[g.b][1], kJoints[g.b][2]}
                    : V3{g.end[0], g.end[1], g.end[2]};
    lengths[s] = std::sqrt(dot(sub(b, a), sub(b, a))) + 2.0 * std::max(g.r0x, g.r1x);
    total += lengths[s];
  }
  const int64_t ring_budget = (V - 2 * kNumSegments) / kAround;
  std::vector<int> rings(kNumSegments);
  int64_t used = 0;
  for (int s = 0; s < kNumSegments; ++s) {
    rings[s] = std::max(3, int(std::floor(ring_budget * lengths[s] / total)));
    used += rings[s];
  }
  for (int s = 0; used < ring_budget; s = (s + 1) % kNumSegments, ++used) ++rings[s];
  while (used > ring_budget) {  // small budgets: the 3-ring minimum overshot
    int big = int(std::max_element(rings.begin(), rings.end()) - rings.begin());
    MSHAPE_CHECK(rings[big] > 3, "make_figure_model: too few vertices");
    --rings[big];
    --used;
  }
  MSHAPE_CHECK(used == ring_budget, "make_figure_model: internal ring budget mismatch");

  std::vector<double> verts;                         // [V,3]
  std::vector<int64_t> faces;                        // [F,3]
  std::vector<int> seg_of;                           // segment of each vertex
  std::vector<double> t_of;                          // position along the segment, 0..1
  std::vector<V3> radial;                            // outward unit radial direction
  std::vector<std::vector<int64_t>> joint_ring(24);  // regressor support per joint
  std::vector<double> joint_ring_dist(24, 1e9);

  for (int s = 0; s < kNumSegments; ++s) {
    const Segment& g = kSegments[s];
    const V3 a{kJoints[g.a][0], kJoints[g.a][1], kJoints[g.a][2]};
    const V3 b = g.b >= 0 ? V3{kJoints[g.b][0], kJoints[g.b][1], kJoints[g.b][2]}
                          : V3{g.end[0], g.end[1], g.end[2]};
    const double L = std::sqrt(dot(sub(b, a), sub(b, a)));
    const V3 d = normalise(sub(b, a));
    // Cross-section frame (u, w) with u x w = d; u is "across" (x-ish for
    // vertical bones), w "front-back" where possible.
    V3 ref = std::fabs(d.z) < 0.9 ? V3{0, 0, 1} : V3{1, 0, 0};
    V3 w = normalise(sub(ref, mul(d, dot(ref, d))));
    V3 u = cross(w, d);  // so that u x w = d
    const int64_t base = int64_t(verts.size() / 3);
    const double cap0 = std::max(g.r0x, g.r0z), cap1 = std::max(g.r1x, g.r1z);
    const int n = rings[s];
    // Ring k at arc parameter q in (0,1) over [-cap0, L + cap1]; within the
    // caps the radius follows a circle so the ends are rounded.
    for (int k = 0; k < n; ++k) {
      const double q = (k + 0.5) / n;
      const double sx = -cap0 + q * (L + cap0 + cap1);
      double scale = 1.0;
      if (sx < 0) scale = std::sqrt(std::max(0.0, 1.0 - (sx / cap0) * (sx / cap0)));
      if (sx > L) scale = std::sqrt(std::max(0.0, 1.0 - ((sx - L) / cap1) * ((sx - L) / cap1)));
      const double t = std::clamp(sx / L, 0.0, 1.0);
      const double rx = (g.r0x + (g.r1x - g.r0x) * t) * scale;
      const double rz = (g.r0z + (g.r1z - g.r0z) * t) * scale;
      const V3 c = add(a, mul(d, sx));
      for (int i = 0; i < kAround; ++i) {
        const double phi = 2.0 * kPi * i / kAround;
        const V3 rad = add(mul(u, std::cos(phi)), mul(w, std::sin(phi)));
        const V3 p = add(c, add(mul(u, rx * std::cos(phi)), mul(w, rz * std::sin(phi))));
        verts.insert(verts.end(), {p.x, p.y, p.z});
        seg_of.push_back(s);
        t_of.push_back(sx / L);
        radial.push_back(rad);
      }
      // Regressor support: the ring closest to each end joint.
      for (int end = 0; end < 2; ++end) {
        const int j = end == 0 ? g.a : g.b;
        if (j < 0) continue;
        const double dist = std::fabs(sx - (end == 0 ? 0.0 : L));
        if (dist < joint_ring_dist[j]) {
          joint_ring_dist[j] = dist;
          joint_ring[j].clear();
          for (int i = 0; i < kAround; ++i)
            joint_ring[j].push_back(base + int64_t(k) * kAround + i);
        }
      }
    }
    const int64_t pole0 = base + int64_t(n) * kAround, pole1 = pole0 + 1;
    const V3 p0 = sub(a, mul(d, cap0)), p1 = add(b, mul(d, cap1));
    verts.insert(verts.end(), {p0.x, p0.y, p0.z, p1.x, p1.y, p1.z});
    seg_of.push_back(s);
    seg_of.push_back(s);
    t_of.push_back(0.0);
    t_of.push_back(1.0);
    radial.push_back(mul(d, -1.0));
    radial.push_back(d);
    // Side quads (outward, counter-clockwise seen from outside).
    for (int k = 0; k + 1 < n; ++k)
      for (int i = 0; i < kAround; ++i) {
        const int64_t i1 = (i + 1) % kAround;
        const int64_t va = base + int64_t(k) * kAround + i, vb = base + int64_t(k) * kAround + i1;
        const int64_t vc = vb + kAround, vd = va + kAround;
        faces.insert(faces.end(), {va, vb, vc, va, vc, vd});
      }
    for (int i = 0; i < kAround; ++i) {
      const int64_t i1 = (i + 1) % kAround;
      faces.insert(faces.end(), {pole0, base + i1, base + i});
      const int64_t top = base + int64_t(n - 1) * kAround;
      faces.insert(faces.end(), {pole1, top + i, top + i1});
    }
  }
  // Pad to exactly V vertices (unused by faces) at the pelvis.
  while (int64_t(verts.size() / 3) < V) {
    verts.insert(verts.end(), {kJoints[0][0], kJoints[0][1], kJoints[0][2]});
    seg_of.push_back(0);
    t_of.push_back(0.5);
    radial.push_back({0, 0, 0});
  }
  MSHAPE_CHECK(int64_t(verts.size() / 3) == V, "make_figure_model: vertex count mismatch");

  const auto f64 = torch::TensorOptions().dtype(torch::kFloat64);
  body::BodyModelData m;
  m.source = "capsule figure model (V=" + std::to_string(V) + ")";
  m.v_template = torch::from_blob(verts.data(), {V, 3}, f64).clone();
  const int64_t F = int64_t(faces.size() / 3);
  m.faces = torch::from_blob(faces.data(), {F, 3}, torch::kInt64).clone();
  m.parents =
      torch::tensor(std::vector<int64_t>(body::kSmplParents.begin(), body::kSmplParents.end()));

  // Skinning: the segment's bone, blended with its parent over the first 25 %
  // of the segment so that bends do not tear the surface.
  at::Tensor weights = torch::zeros({V, 24}, f64);
  at::Tensor labels = torch::zeros({V}, torch::kInt64);
  auto W = weights.accessor<double, 2>();
  auto Lb = labels.accessor<int64_t, 1>();
  const auto& parents = body::kSmplParents;
  for (int64_t v = 0; v < V; ++v) {
    const Segment& g = kSegments[seg_of[v]];
    const int bone = g.bone;
    const int64_t parent = parents[bone];
    const double t = t_of[v];
    double wb = 1.0;
    if (parent >= 0 && t < 0.25) wb = 0.5 + 0.5 * std::max(0.0, t) / 0.25;
    W[v][bone] += wb;
    if (wb < 1.0) W[v][parent] += 1.0 - wb;
    Lb[v] = bone;
  }
  m.weights = weights;
  m.part_labels = labels;

  at::Tensor jreg = torch::zeros({24, V}, f64);
  for (int j = 0; j < 24; ++j) {
    MSHAPE_CHECK(!joint_ring[j].empty(), "make_figure_model: joint ", j, " has no ring");
    for (int64_t v : joint_ring[j]) jreg[j][v] = 1.0 / double(joint_ring[j].size());
  }
  m.J_regressor = jreg;

  // Shape directions [V,3,NB] (metres per unit beta): 0 overall size (6 %
  // about the pelvis), 1 overall girth (+1.2 cm radially), 2..9 regional girth
  // with deterministic random signs, beyond that small random smooth offsets.
  Rng rng(o.seed, stream_id("figure_model"), 0);
  at::Tensor sd = torch::zeros({V, 3, o.num_betas}, f64);
  auto S = sd.accessor<double, 3>();
  std::vector<double> group_sign(12);
  for (double& g : group_sign) g = rng.bernoulli(0.5) ? 1.0 : -1.0;
  for (int64_t v = 0; v < V; ++v) {
    const double* p = &verts[3 * v];
    const V3 rad = radial[v];
    const int group = kSegments[seg_of[v]].group;
    for (int c = 0; c < 3; ++c) S[v][c][0] = 0.06 * (p[c] - kJoints[0][c]);
    const double rc[3] = {rad.x, rad.y, rad.z};
    for (int c = 0; c < 3; ++c) S[v][c][1] = 0.012 * rc[c];
    for (int k = 2; k < o.num_betas; ++k) {
      const double amp = (k <= 9 && group == k) ? 0.008 * group_sign[k] : 0.0;
      for (int c = 0; c < 3; ++c) S[v][c][k] = amp * rc[c];
    }
  }
  m.shapedirs = sd;
  if (o.pose_blendshapes) {
    auto gen = at::detail::createCPUGenerator(o.seed);
    m.posedirs = torch::randn({V, 3, body::kNumPoseBlend}, gen, f64) * 1e-4;
  } else {
    m.posedirs = torch::zeros({V, 3, body::kNumPoseBlend}, f64);
  }

  // COCO face keypoints on the head segment: nose = most frontal vertex near
  // eye height; eyes ±3 cm to the sides on the front; ears = most lateral.
  const int head_seg = 6;
  auto best = [&](auto score) {
    int64_t arg = -1;
    double bs = -1e18;
    for (int64_t v = 0; v < V; ++v) {
      if (seg_of[v] != head_seg) continue;
      const double sc = score(&verts[3 * v]);
      if (sc > bs) {
        bs = sc;
        arg = v;
      }
    }
    return arg;
  };
  const double eye_y = 0.44;
  const int64_t nose = best([&](const double* p) { return p[2] - 4.0 * std::fabs(p[1] - 0.42); });
  const int64_t leye = best([&](const double* p) {
    return p[2] - 4.0 * std::fabs(p[1] - eye_y) - 4.0 * std::fabs(p[0] - 0.035);
  });
  const int64_t reye = best([&](const double* p) {
    return p[2] - 4.0 * std::fabs(p[1] - eye_y) - 4.0 * std::fabs(p[0] + 0.035);
  });
  const int64_t lear = best([&](const double* p) { return p[0] - 4.0 * std::fabs(p[1] - 0.42); });
  const int64_t rear = best([&](const double* p) { return -p[0] - 4.0 * std::fabs(p[1] - 0.42); });
  m.coco_face_vertex_ids = torch::tensor(std::vector<int64_t>{nose, leye, reye, lear, rear});
  body::validate_body_model(m, m.source);
  return m;
}

body::BodyModel load_generator_body_model(const std::string& spec, int num_betas) {
  body::BodyModelOptions bo;
  bo.num_betas = num_betas;
  if (spec == "figure" || spec.rfind("figure:", 0) == 0) {
    FigureModelOptions fo;
    fo.num_betas = std::max<int64_t>(num_betas, 2);
    if (spec.size() > 7) {
      try {
        fo.num_vertices = std::stoll(spec.substr(7));
      } catch (const std::exception&) {
        fail("body model spec '", spec, "': expected figure:<vertices>");
      }
    }
    body::BodyModel m(make_figure_model(fo), bo);
    m->to(torch::kFloat);
    return m;
  }
  bo.model_path = spec;
  body::BodyModel m(bo);
  m->to(torch::kFloat);
  return m;
}

}  // namespace mshape::synth
