#include "bodybuild/open_model.h"

#include <spdlog/spdlog.h>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <utility>
#include <vector>

#include "bodybuild/open_model_shape.h"
#include "core/error.h"
#include "core/timer.h"

namespace mshape::body {

const std::array<const char*, kOpenNumJoints> kOpenJointNames = {
    "pelvis",     "left_hip",    "right_hip",    "spine1",      "left_knee",     "right_knee",
    "spine2",     "left_ankle",  "right_ankle",  "spine3",      "left_foot",     "right_foot",
    "neck",       "left_collar", "right_collar", "head",        "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist",   "right_wrist", "left_hand",     "right_hand"};

void OpenBodyOptions::visit(OptionsVisitor& v) {
  v.field("seed", seed);
  v.field("population", population);
  v.field("num_betas", num_betas);
  v.field("grid_spacing", grid_spacing);
  v.field("target_vertices", target_vertices);
  v.field("relax_iterations", relax_iterations);
  v.field("weight_diffusion_iterations", weight_diffusion_iterations);
}

void OpenBodyOptions::check() const {
  MSHAPE_CHECK(population >= 100, "population must be >= 100");
  MSHAPE_CHECK(num_betas >= 1 && num_betas <= 20, "num_betas must be in [1,20]");
  MSHAPE_CHECK(grid_spacing >= 0.004 && grid_spacing <= 0.015,
               "grid_spacing must be in [0.004,0.015] m");
  MSHAPE_CHECK(target_vertices >= 3000 && target_vertices <= 8000,
               "target_vertices must be in [3000,8000]");
  MSHAPE_CHECK(relax_iterations >= 0, "relax_iterations must be >= 0");
  MSHAPE_CHECK(weight_diffusion_iterations >= 0,
               "weight_diffusion_iterations must be >= 0");
}

namespace {

using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;

using open_detail::BodyShape;
using open_detail::bone_end;
using open_detail::bone_frame;
using open_detail::Frame;
using open_detail::Skeleton;
using open_detail::template_skeleton;
// ---------------------------------------------------------------------------
// Deterministic normal variates (Box-Muller on mt19937_64, whose output is
// specified by the standard, unlike std::normal_distribution's).
class Rng {
 public:
  explicit Rng(uint64_t seed) : gen_(seed) {}
  double uniform() { return (double(gen_() >> 11) + 0.5) * (1.0 / 9007199254740992.0); }
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = uniform(), u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2 * M_PI * u2);
    has_spare_ = true;
    return r * std::cos(2 * M_PI * u2);
  }

 private:
  std::mt19937_64 gen_;
  bool has_spare_ = false;
  double spare_ = 0;
};

// ---------------------------------------------------------------------------
// Anthropometric parameters of the shape map (all are absolute factors
// relative to the template: 1 = template).
enum Param {
  kTorsoLen,
  kNeckLen,
  kHeadSize,
  kUpperArmLen,
  kForearmLen,
  kHandSize,
  kThighLen,
  kShankLen,
  kFootLen,
  kShoulderWidth,
  kHipWidth,
  kHipSoft,
  kPelvisFront,
  kButtock,
  kWaistWidth,
  kBelly,
  kWaistBack,
  kChestWidth,
  kChestFront,
  kChestBack,
  kNeckGirth,
  kUpperArmGirth,
  kForearmGirth,
  kThighGirth,
  kCalfGirth,
  kNumParams
};

using Combo = std::vector<std::pair<int, double>>;  // sum of coef * q[param]

struct PartParams {
  Combo along, e1p, e1n, e2p, e2n;
};

double eval_combo(const Combo& c, const Eigen::VectorXd& q) {
  double s = 0;
  for (const auto& [i, w] : c) s += w * q[i];
  return s;
}

struct ShapeMap {
  std::array<Vec3, kOpenNumJoints> J;  // template joints
  std::array<Frame, kOpenNumJoints> fr;
  std::array<PartParams, kOpenNumJoints> pp;
  std::array<std::array<int, 3>, kOpenNumJoints> offset_param;  // x,y,z factor of offset to parent
  // Per vertex: (part, weight, local coordinates along d, e1, e2).
  struct Local {
    int part;
    double w;
    Vec3 c;
  };
  std::vector<std::vector<Local>> local;

  void joints(const Eigen::VectorXd& q, std::array<Vec3, kOpenNumJoints>* out) const {
    auto& Jn = *out;
    Jn[0] = J[0];
    for (int c = 1; c < kOpenNumJoints; ++c) {
      const int p = kSmplParents[c];
      const Vec3 off = J[c] - J[p];
      Jn[c] = Jn[p] + Vec3(off.x() * q[offset_param[c][0]], off.y() * q[offset_param[c][1]],
                           off.z() * q[offset_param[c][2]]);
    }
  }
  Eigen::MatrixXd vertices(const Eigen::VectorXd& q) const {
    std::array<Vec3, kOpenNumJoints> Jn;
    joints(q, &Jn);
    std::array<std::array<double, 5>, kOpenNumJoints> f;
    for (int j = 0; j < kOpenNumJoints; ++j)
      f[j] = {eval_combo(pp[j].along, q), eval_combo(pp[j].e1p, q), eval_combo(pp[j].e1n, q),
              eval_combo(pp[j].e2p, q), eval_combo(pp[j].e2n, q)};
    Eigen::MatrixXd V(local.size(), 3);
    for (size_t v = 0; v < local.size(); ++v) {
      Vec3 p = Vec3::Zero();
      for (const auto& l : local[v]) {
        const auto& g = f[l.part];
        const auto& F = fr[l.part];
        p += l.w * (Jn[l.part] + F.d * (g[0] * l.c.x()) +
                    F.e1 * ((l.c.y() >= 0 ? g[1] : g[2]) * l.c.y()) +
                    F.e2 * ((l.c.z() >= 0 ? g[3] : g[4]) * l.c.z()));
      }
      V.row(static_cast<int>(v)) = p.transpose();
    }
    return V;
  }
};

ShapeMap make_shape_map(const Skeleton& sk, const Eigen::MatrixXd& V, const Eigen::MatrixXd& W) {
  ShapeMap m;
  m.J = sk.joint;
  for (int j = 0; j < kOpenNumJoints; ++j) m.fr[j] = bone_frame(bone_end(sk, j) - sk.joint[j]);
  auto all = [](int p) { return PartParams{{{p, 1}}, {{p, 1}}, {{p, 1}}, {{p, 1}}, {{p, 1}}}; };
  auto rad = [](int along, int r) {
    return PartParams{{{along, 1}}, {{r, 1}}, {{r, 1}}, {{r, 1}}, {{r, 1}}};
  };
  auto lr = [&](int l, const PartParams& p) { m.pp[l] = p, m.pp[l + 1] = p; };
  m.pp[0] = {
      {{kTorsoLen, 1}}, {{kHipSoft, 1}}, {{kHipSoft, 1}}, {{kPelvisFront, 1}}, {{kButtock, 1}}};
  m.pp[3] = {
      {{kTorsoLen, 1}}, {{kWaistWidth, 1}}, {{kWaistWidth, 1}}, {{kBelly, 1}}, {{kWaistBack, 1}}};
  m.pp[6] = {{{kTorsoLen, 1}},
             {{kWaistWidth, 0.5}, {kChestWidth, 0.5}},
             {{kWaistWidth, 0.5}, {kChestWidth, 0.5}},
             {{kBelly, 0.5}, {kChestFront, 0.5}},
             {{kWaistBack, 0.5}, {kChestBack, 0.5}}};
  m.pp[9] = {{{kTorsoLen, 1}},
             {{kChestWidth, 1}},
             {{kChestWidth, 1}},
             {{kChestFront, 1}},
             {{kChestBack, 1}}};
  m.pp[12] = rad(kNeckLen, kNeckGirth);
  m.pp[15] = all(kHeadSize);
  lr(13, PartParams{{{kShoulderWidth, 1}},
                    {{kUpperArmGirth, 1}},
                    {{kUpperArmGirth, 1}},
                    {{kChestFront, 1}},
                    {{kChestBack, 1}}});
  lr(16, rad(kUpperArmLen, kUpperArmGirth));
  lr(18, rad(kForearmLen, kForearmGirth));
  lr(20, all(kHandSize));
  lr(22, all(kHandSize));
  lr(1, rad(kThighLen, kThighGirth));
  lr(4, rad(kShankLen, kCalfGirth));
  lr(7, all(kFootLen));
  lr(10, all(kFootLen));
  auto off = [&](int c, int px, int py, int pz) { m.offset_param[c] = {px, py, pz}; };
  for (int c : {3, 6, 9, 12}) off(c, kTorsoLen, kTorsoLen, kTorsoLen);
  for (int s = 0; s < 2; ++s) {
    off(1 + s, kHipWidth, kTorsoLen, kTorsoLen);
    off(4 + s, kThighLen, kThighLen, kThighLen);
    off(7 + s, kShankLen, kShankLen, kShankLen);
    off(10 + s, kFootLen, kFootLen, kFootLen);
    off(13 + s, kShoulderWidth, kTorsoLen, kTorsoLen);
    off(16 + s, kShoulderWidth, kTorsoLen, kTorsoLen);
    off(18 + s, kUpperArmLen, kUpperArmLen, kUpperArmLen);
    off(20 + s, kForearmLen, kForearmLen, kForearmLen);
    off(22 + s, kHandSize, kHandSize, kHandSize);
  }
  off(15, kNeckLen, kNeckLen, kNeckLen);
  off(0, 0, 0, 0);
  m.local.resize(V.rows());
  for (int v = 0; v < V.rows(); ++v) {
    const Vec3 p = V.row(v).transpose();
    for (int j = 0; j < kOpenNumJoints; ++j) {
      if (W(v, j) <= 0) continue;
      const Vec3 r = p - sk.joint[j];
      m.local[v].push_back(
          {j, W(v, j), Vec3(r.dot(m.fr[j].d), r.dot(m.fr[j].e1), r.dot(m.fr[j].e2))});
    }
  }
  return m;
}

// One body of the population: sex-specific means (ANSUR II statures,
// relative proportion offsets), a shared "mass" factor driving all girths
// (circumferences vary ~3x more than lengths and are strongly correlated),
// and independent regional variation.
Eigen::VectorXd sample_params(Rng& rng, bool female, double template_stature, double* stature_out) {
  const double H = female ? 1.629 + 0.065 * rng.normal() : 1.756 + 0.070 * rng.normal();
  const double s = H / template_stature;
  const double m = rng.normal();          // mass / adiposity factor
  const double limb = rng.normal();       // long-limbed vs long-torso
  const double sx = female ? -1.0 : 1.0;  // sex pattern sign
  Eigen::VectorXd q(kNumParams);
  auto len = [&](double off, double cv, double limb_load) {
    const double z = limb_load * limb + std::sqrt(1 - limb_load * limb_load) * rng.normal();
    return s * (1 + sx * off + cv * z);
  };
  const double sg = std::pow(s, 0.7);  // girths grow less than proportionally with stature
  auto girth = [&](double off, double cv, double rho) {
    const double z = rho * m + std::sqrt(1 - rho * rho) * rng.normal();
    return std::max(0.55, sg * (1 + sx * off + cv * z));
  };
  q[kTorsoLen] = len(0.0, 0.025, -0.5);
  q[kNeckLen] = len(0.02, 0.05, 0.0);
  q[kHeadSize] = std::sqrt(s) * (1 + sx * 0.02 + 0.03 * rng.normal());
  q[kUpperArmLen] = len(0.01, 0.03, 0.6);
  q[kForearmLen] = len(0.015, 0.03, 0.6);
  q[kHandSize] = len(0.035, 0.04, 0.3);
  q[kThighLen] = len(0.0, 0.03, 0.6);
  q[kShankLen] = len(0.0, 0.03, 0.6);
  q[kFootLen] = len(0.03, 0.04, 0.3);
  q[kShoulderWidth] = s * (1 + sx * 0.045 + 0.035 * rng.normal() + 0.015 * m);
  q[kHipWidth] = s * (1 - sx * 0.03 + 0.03 * rng.normal() + 0.02 * m);
  q[kHipSoft] = girth(-0.04, 0.07, 0.85);
  q[kPelvisFront] = girth(0.0, 0.13, 0.85);
  q[kButtock] = girth(-0.06, 0.10, 0.8);
  q[kWaistWidth] = girth(0.04, 0.09, 0.9);
  q[kBelly] = girth(0.05, 0.20, 0.9);
  q[kWaistBack] = girth(0.02, 0.08, 0.8);
  q[kChestWidth] = girth(0.045, 0.06, 0.8);
  q[kChestFront] = girth(-0.09, 0.11, 0.75);
  q[kChestBack] = girth(0.03, 0.06, 0.75);
  q[kNeckGirth] = girth(0.08, 0.07, 0.8);
  q[kUpperArmGirth] = girth(0.07, 0.10, 0.85);
  q[kForearmGirth] = girth(0.07, 0.07, 0.8);
  q[kThighGirth] = girth(-0.03, 0.09, 0.85);
  q[kCalfGirth] = girth(0.01, 0.07, 0.75);
  *stature_out = H;
  return q;
}

// ---------------------------------------------------------------------------
// Convex least squares on the simplex (accelerated projected gradient).
void project_simplex(Eigen::VectorXd& w) {
  Eigen::VectorXd u = w;
  std::sort(u.data(), u.data() + u.size(), std::greater<double>());
  double css = 0, theta = 0;
  for (int i = 0; i < u.size(); ++i) {
    css += u[i];
    const double t = (css - 1) / (i + 1);
    if (u[i] - t > 0) theta = t;
  }
  w = (w.array() - theta).cwiseMax(0.0);
}

Eigen::VectorXd simplex_least_squares(const Eigen::MatrixXd& H, const Eigen::VectorXd& g,
                                      int iters) {
  const int n = static_cast<int>(g.size());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(H, Eigen::EigenvaluesOnly);
  const double L = std::max(es.eigenvalues().maxCoeff(), 1e-30);
  Eigen::VectorXd w = Eigen::VectorXd::Constant(n, 1.0 / n), y = w, prev = w;
  double tk = 1;
  for (int it = 0; it < iters; ++it) {
    Eigen::VectorXd x = y - (H * y - g) / L;
    project_simplex(x);
    const double tn = 0.5 * (1 + std::sqrt(1 + 4 * tk * tk));
    y = x + ((tk - 1) / tn) * (x - prev);
    prev = x;
    tk = tn;
  }
  return prev;
}

Eigen::Vector3d row3(const Eigen::MatrixXd& M, int r) { return M.row(r).transpose(); }

}  // namespace

// ---------------------------------------------------------------------------

Eigen::MatrixXd OpenBodyModel::shaped_vertices(const Eigen::VectorXd& betas) const {
  MSHAPE_CHECK(betas.size() <= num_betas(), "open body model: got ", betas.size(),
               " betas, the model has ", num_betas());
  const int V = num_vertices();
  Eigen::VectorXd flat = shapedirs.leftCols(betas.size()) * betas;
  Eigen::MatrixXd out = v_template;
  for (int v = 0; v < V; ++v) out.row(v) += flat.segment<3>(3 * v).transpose();
  return out;
}

Eigen::MatrixXd OpenBodyModel::rest_joints(const Eigen::VectorXd& betas) const {
  return J_regressor * shaped_vertices(betas);
}

double stature(const Eigen::MatrixXd& vertices) {
  return vertices.col(1).maxCoeff() - vertices.col(1).minCoeff();
}

OpenBodyModel build_open_body_model(const OpenBodyOptions& opt) {
  opt.check();
  const Timer timer;
  auto elapsed = [&] { return timer.seconds(); };
  const Skeleton sk = template_skeleton();
  const BodyShape shape(sk);

  // 1. Sample the field and extract the template surface.
  ScalarGrid grid;
  grid.spacing = opt.grid_spacing;
  const Vec3 lo(-0.93, -1.17, -0.23), hi(0.93, 0.58, 0.27);
  // Offsetting the nodes from the symmetry plane x = 0 (and from round
  // coordinates) avoids exactly degenerate iso-triangles there.
  grid.origin = lo + grid.spacing * Vec3(0.37, 0.29, 0.41);
  grid.nx = static_cast<int>(std::ceil((hi.x() - lo.x()) / grid.spacing)) + 1;
  grid.ny = static_cast<int>(std::ceil((hi.y() - lo.y()) / grid.spacing)) + 1;
  grid.nz = static_cast<int>(std::ceil((hi.z() - lo.z()) / grid.spacing)) + 1;
  grid.values.resize(size_t(grid.nx) * grid.ny * grid.nz);
  // Coarse-to-fine: the field is evaluated on a 4x coarser grid first; a fine
  // node whose coarse cell has all corners of one sign and farther from the
  // surface than twice the cell diagonal cannot be near the surface (the
  // field is close to a distance), so it takes a corner's value.
  constexpr int kC = 4;
  const int cx = (grid.nx - 1) / kC + 2, cy = (grid.ny - 1) / kC + 2, cz = (grid.nz - 1) / kC + 2;
  std::vector<float> coarse(size_t(cx) * cy * cz);
  for (int k = 0; k < cz; ++k)
    for (int j = 0; j < cy; ++j)
      for (int i = 0; i < cx; ++i)
        coarse[i + size_t(cx) * (j + size_t(cy) * k)] =
            static_cast<float>(shape.field(grid.origin + grid.spacing * kC * Vec3(i, j, k)));
  const double margin = 2.0 * std::sqrt(3.0) * kC * grid.spacing;
  for (int k = 0; k < grid.nz; ++k)
    for (int j = 0; j < grid.ny; ++j)
      for (int i = 0; i < grid.nx; ++i) {
        const int ci = i / kC, cj = j / kC, ck = k / kC;
        float vmin = 1e30f, vmax = -1e30f;
        for (int c = 0; c < 8; ++c) {
          const float v = coarse[(ci + (c & 1)) + size_t(cx) * ((cj + ((c >> 1) & 1)) +
                                                                size_t(cy) * (ck + (c >> 2)))];
          vmin = std::min(vmin, v);
          vmax = std::max(vmax, v);
        }
        float& out = grid.values[i + size_t(grid.nx) * (j + size_t(grid.ny) * k)];
        if (vmin > margin)
          out = vmin;
        else if (vmax < -margin)
          out = vmax;
        else
          out = static_cast<float>(shape.field(grid.origin + grid.spacing * Vec3(i, j, k)));
      }
  TriMesh mesh = marching_tetrahedra(grid);
  spdlog::debug("open body model: marching tetrahedra {} vertices, {} faces ({:.1f} s)",
                mesh.num_vertices(), mesh.num_faces(), elapsed());
  DecimateOptions dopt;
  dopt.target_vertices = opt.target_vertices;
  mesh = decimate_qem(mesh, dopt);
  spdlog::debug("open body model: decimated ({:.1f} s)", elapsed());
  // Decimation leaves a faceted, irregular surface: flip edges toward better
  // angles, then alternate tangential relaxation with projection back onto
  // the implicit surface (smooth, accurate, well-shaped triangles).
  const ScalarField field = [&](const Vec3& p) { return shape.field(p); };
  const VectorField grad = [&](const Vec3& p) { return shape.gradient(p); };
  for (int round = 0; round < 2; ++round) {
    improve_by_flips(mesh);
    relax_onto_surface(mesh, field, grad, opt.relax_iterations);
  }
  improve_by_flips(mesh);
  const int V = mesh.num_vertices();
  spdlog::debug("open body model: refined surface {} vertices, {} faces ({:.1f} s)", V,
                mesh.num_faces(), elapsed());

  // 2. Parts and skinning weights: one-hot part ownership, diffused over the
  // mesh graph (the transition then spans a few edges across each joint),
  // restricted to the part's own bone and its tree neighbours.
  const auto nb = vertex_neighbors(mesh.faces, V);
  std::vector<int> owner(V);
  for (int v = 0; v < V; ++v) owner[v] = shape.owner(mesh.vertices.row(v).transpose());
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(V, kOpenNumJoints);
  for (int v = 0; v < V; ++v) W(v, owner[v]) = 1;
  for (int it = 0; it < opt.weight_diffusion_iterations; ++it) {
    Eigen::MatrixXd Wn(V, kOpenNumJoints);
    for (int v = 0; v < V; ++v) {
      Eigen::RowVectorXd m = Eigen::RowVectorXd::Zero(kOpenNumJoints);
      for (int u : nb[v]) m += W.row(u);
      Wn.row(v) = 0.5 * W.row(v) + 0.5 * m / double(nb[v].size());
    }
    W = Wn;
  }
  for (int v = 0; v < V; ++v) {
    const int p = owner[v];
    for (int j = 0; j < kOpenNumJoints; ++j) {
      const bool near = j == p || kSmplParents[p] == j || kSmplParents[j] == p;
      if (!near || W(v, j) < 0.01) W(v, j) = 0;
    }
    W.row(v) /= W.row(v).sum();
  }

  // 3. Shape map and population PCA. The map q -> vertices is affine, so the
  // vertex covariance of the sampled population is exactly M C M^T with C the
  // parameters' sample covariance.
  const ShapeMap smap = make_shape_map(sk, mesh.vertices, W);
  const Eigen::VectorXd q1 = Eigen::VectorXd::Ones(kNumParams);
  const Eigen::MatrixXd Vt = smap.vertices(q1);
  auto flat = [&](const Eigen::VectorXd& q) {
    Eigen::MatrixXd X = smap.vertices(q).transpose();
    return Eigen::VectorXd(Eigen::Map<Eigen::VectorXd>(X.data(), 3 * V));
  };
  const Eigen::VectorXd origin = flat(Eigen::VectorXd::Zero(kNumParams));
  Eigen::MatrixXd M(3 * V, kNumParams);
  for (int k = 0; k < kNumParams; ++k)
    M.col(k) = flat(Eigen::VectorXd::Unit(kNumParams, k)) - origin;
  int top = 0, sole = 0;
  Vt.col(1).maxCoeff(&top);
  Vt.col(1).minCoeff(&sole);
  const Eigen::RowVectorXd stature_row = M.row(3 * top + 1) - M.row(3 * sole + 1);
  const double template_stature = stature_row.sum();  // q = 1

  Rng rng(static_cast<uint64_t>(opt.seed) * 0x9E3779B97F4A7C15ULL + 12345);
  Eigen::MatrixXd Q(opt.population, kNumParams);
  for (int i = 0; i < opt.population; ++i) {
    double H = 0;
    Eigen::VectorXd q = sample_params(rng, (i % 2) == 1, template_stature, &H);
    // The length factors were drawn independently and do not add up to the
    // sampled stature exactly: rescale the body (stature is linear in q).
    q *= H / stature_row.dot(q);
    Q.row(i) = q.transpose();
  }
  const Eigen::VectorXd qmean = Q.colwise().mean().transpose();
  const Eigen::MatrixXd Qc = Q.rowwise() - qmean.transpose();
  const Eigen::MatrixXd C = (Qc.transpose() * Qc) / double(opt.population - 1);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ces(C);
  const Eigen::MatrixXd L =
      ces.eigenvectors() * ces.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  Eigen::BDCSVD<Eigen::MatrixXd> svd(M * L, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd sig = svd.singularValues();
  const int B = opt.num_betas;
  MSHAPE_CHECK(B <= sig.size(), "open body model: num_betas exceeds the parameter count");

  OpenBodyModel model;
  model.faces = mesh.faces;
  model.weights = W;
  model.part_labels.resize(V);
  for (int v = 0; v < V; ++v) {
    // Re-apply the neighbourhood rule around the final label (the argmax may
    // differ from the owner near a joint); the max entry survives, so the
    // label is unchanged.
    model.weights.row(v).maxCoeff(&model.part_labels[v]);
    const int q = model.part_labels[v];
    for (int j = 0; j < kOpenNumJoints; ++j)
      if (!(j == q || kSmplParents[q] == j || kSmplParents[j] == q)) model.weights(v, j) = 0;
    model.weights.row(v) /= model.weights.row(v).sum();
  }
  const Eigen::VectorXd vmean = origin + M * qmean;
  model.v_template = Eigen::Map<const Eigen::MatrixXd>(vmean.data(), 3, V).transpose();
  model.shapedirs.resize(3 * V, B);
  Eigen::MatrixXd qdirs(kNumParams, B);
  for (int k = 0; k < B; ++k) {
    Eigen::VectorXd qd = L * svd.matrixV().col(k);
    const double orient = k == 0 ? stature_row.dot(qd) : qd.sum();
    const double sign = orient < 0 ? -1.0 : 1.0;
    qdirs.col(k) = sign * qd;
    model.shapedirs.col(k) = sign * sig[k] * svd.matrixU().col(k);
  }
  model.explained_variance_ratio = sig.head(B).array().square() / sig.squaredNorm();

  spdlog::debug("open body model: shape space ({:.1f} s)", elapsed());
  // 4. Joints of the mean body and their motion along each direction.
  std::array<Vec3, kOpenNumJoints> Jm;
  smap.joints(qmean, &Jm);
  model.rest_joints_designed.resize(kOpenNumJoints, 3);
  for (int j = 0; j < kOpenNumJoints; ++j) model.rest_joints_designed.row(j) = Jm[j].transpose();
  std::vector<std::array<Vec3, kOpenNumJoints>> dJ(B);
  for (int k = 0; k < B; ++k) {
    std::array<Vec3, kOpenNumJoints> Jk;
    smap.joints(qmean + qdirs.col(k), &Jk);
    for (int j = 0; j < kOpenNumJoints; ++j) dJ[k][j] = Jk[j] - Jm[j];
  }

  // J_regressor: for each joint a ring of vertices in a slab across the bone
  // that enters the joint, from the two parts meeting there; convex weights
  // fitted so the ring reproduces the joint for the mean body and follows it
  // along every shape direction, plus a small ridge term that spreads weight
  // around the ring.
  model.J_regressor = Eigen::MatrixXd::Zero(kOpenNumJoints, V);
  const Eigen::MatrixXd& Vm = model.v_template;
  for (int j = 0; j < kOpenNumJoints; ++j) {
    const int par = kSmplParents[j];
    Vec3 n = par < 0 ? Vec3::UnitY() : smap.fr[par].d;
    if (j == 10 || j == 11) n = smap.fr[j].d;  // foot: across the foot, not the ankle bone
    double radius = 0.12;
    if (j == 0 || j == 3 || j == 6 || j == 9) radius = 0.25;
    if (j == 4 || j == 5 || j == 18 || j == 19) radius = 0.09;
    if (j == 7 || j == 8 || j == 10 || j == 11 || j >= 20) radius = 0.07;
    std::vector<int> ring;
    for (double slab = 0.012; ring.size() < 12 && slab < 0.1; slab *= 1.5) {
      ring.clear();
      for (int v = 0; v < V; ++v) {
        const int p = model.part_labels[v];
        // Parts one tree step from the joint or from its parent (own part,
        // parent, children, siblings, grandparent): the ring closes around
        // the joint without reaching distant limbs.
        const bool part_ok = p == j || p == par || kSmplParents[p] == j ||
                             (par >= 0 && (kSmplParents[p] == par || p == kSmplParents[par]));
        if (!part_ok) continue;
        const Vec3 r = row3(Vm, v) - Jm[j];
        if (std::abs(r.dot(n)) < slab && r.norm() < radius) ring.push_back(v);
      }
    }
    MSHAPE_CHECK(ring.size() >= 4, "open body model: no vertex ring around joint ",
                 kOpenJointNames[j]);
    const int n_ring = static_cast<int>(ring.size());
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n_ring, n_ring);
    Eigen::VectorXd g = Eigen::VectorXd::Zero(n_ring);
    auto add = [&](const Eigen::MatrixXd& X, const Vec3& t, double c) {
      H += c * X.transpose() * X;
      g += c * X.transpose() * t;
    };
    Eigen::MatrixXd X(3, n_ring);
    for (int i = 0; i < n_ring; ++i) X.col(i) = row3(Vm, ring[i]);
    add(X, Jm[j], 1.0);
    for (int k = 0; k < B; ++k) {
      for (int i = 0; i < n_ring; ++i) X.col(i) = model.shapedirs.block<3, 1>(3 * ring[i], k);
      add(X, dJ[k][j], 1.0);
    }
    H += 1e-5 * Eigen::MatrixXd::Identity(n_ring, n_ring) * (radius * radius);
    const Eigen::VectorXd w = simplex_least_squares(H, g, 1500);
    for (int i = 0; i < n_ring; ++i) model.J_regressor(j, ring[i]) = w[i];
    model.J_regressor.row(j) /= model.J_regressor.row(j).sum();
  }

  // 5. COCO face keypoint vertices: nearest head vertices to designed landmarks (eyes and
  // nose searched on the front half of the head, by x/y only).
  auto nearest = [&](const Vec3& target, bool front_xy) {
    int best = -1;
    double bd = 1e300;
    for (int v = 0; v < V; ++v) {
      if (model.part_labels[v] != 15) continue;
      const Vec3 p = row3(Vm, v);
      if (front_xy && p.z() <= 0.02) continue;
      const double d = front_xy ? (p - target).head<2>().squaredNorm() : (p - target).squaredNorm();
      if (d < bd) bd = d, best = v;
    }
    MSHAPE_CHECK(best >= 0, "open body model: no head vertex for a face keypoint");
    return best;
  };
  model.coco_face_vertex_ids = {
      nearest(Vec3(0, 0.43, 0), true), nearest(Vec3(0.032, 0.455, 0), true),
      nearest(Vec3(-0.032, 0.455, 0), true), nearest(Vec3(0.095, 0.44, -0.012), false),
      nearest(Vec3(-0.095, 0.44, -0.012), false)};
  double max_res = 0;
  const Eigen::MatrixXd Jr = model.J_regressor * Vm;
  for (int j = 0; j < kOpenNumJoints; ++j)
    max_res = std::max(max_res, (row3(Jr, j) - Jm[j]).norm());
  spdlog::info(
      "open body model: V={} F={} stature {:.3f} m, 10-direction variance {:.1f}%, max joint "
      "regression residual {:.2f} mm ({:.1f} s)",
      V, model.faces.rows(), stature(Vm), 100 * model.explained_variance_ratio.sum(), 1e3 * max_res,
      elapsed());
  return model;
}

namespace {
template <class T>
io::NpyArray make_array(io::DType dt, std::vector<int64_t> shape, const std::vector<T>& v) {
  io::NpyArray a;
  a.dtype = dt;
  a.shape = std::move(shape);
  a.itemsize = sizeof(T);
  a.data.resize(v.size() * sizeof(T));
  if (!v.empty()) std::memcpy(a.data.data(), v.data(), a.data.size());
  return a;
}
}  // namespace

io::Npz open_body_model_to_npz(const OpenBodyModel& m) {
  const int V = m.num_vertices(), B = m.num_betas(), F = static_cast<int>(m.faces.rows());
  io::Npz npz;
  std::vector<float> buf(size_t(V) * 3);
  for (int v = 0; v < V; ++v)
    for (int c = 0; c < 3; ++c) buf[3 * v + c] = static_cast<float>(m.v_template(v, c));
  npz["v_template"] = make_array(io::DType::kFloat32, {V, 3}, buf);
  buf.assign(size_t(V) * 3 * B, 0.f);
  for (int r = 0; r < 3 * V; ++r)
    for (int k = 0; k < B; ++k) buf[size_t(r) * B + k] = static_cast<float>(m.shapedirs(r, k));
  npz["shapedirs"] = make_array(io::DType::kFloat32, {V, 3, B}, buf);
  buf.assign(size_t(V) * 3 * 207, 0.f);
  npz["posedirs"] = make_array(io::DType::kFloat32, {V, 3, 207}, buf);
  buf.assign(size_t(kOpenNumJoints) * V, 0.f);
  for (int j = 0; j < kOpenNumJoints; ++j)
    for (int v = 0; v < V; ++v) buf[size_t(j) * V + v] = static_cast<float>(m.J_regressor(j, v));
  npz["J_regressor"] = make_array(io::DType::kFloat32, {kOpenNumJoints, V}, buf);
  for (int v = 0; v < V; ++v)
    for (int j = 0; j < kOpenNumJoints; ++j)
      buf[size_t(v) * kOpenNumJoints + j] = static_cast<float>(m.weights(v, j));
  npz["weights"] = make_array(io::DType::kFloat32, {V, kOpenNumJoints}, buf);
  std::vector<int64_t> kin(2 * kOpenNumJoints);
  for (int j = 0; j < kOpenNumJoints; ++j) {
    kin[j] = m.parents[j] < 0 ? int64_t(4294967295LL) : m.parents[j];
    kin[kOpenNumJoints + j] = j;
  }
  npz["kintree_table"] = make_array(io::DType::kInt64, {2, kOpenNumJoints}, kin);
  std::vector<int64_t> f(size_t(F) * 3);
  for (int i = 0; i < F; ++i)
    for (int c = 0; c < 3; ++c) f[3 * i + c] = m.faces(i, c);
  npz["f"] = make_array(io::DType::kInt64, {F, 3}, f);
  std::vector<int64_t> parts(m.part_labels.data(), m.part_labels.data() + V);
  npz["part_labels"] = make_array(io::DType::kInt64, {V}, parts);
  std::vector<int64_t> coco(m.coco_face_vertex_ids.begin(), m.coco_face_vertex_ids.end());
  npz["coco_face_vertex_ids"] = make_array(io::DType::kInt64, {5}, coco);
  return npz;
}

void save_open_body_model(const std::string& path, const OpenBodyModel& model) {
  io::save_npz(path, open_body_model_to_npz(model), true);
}

}  // namespace mshape::body
