// Open body model: mesh validity, shape space, joints, skinning and posing
// through the project's own loader and LBS layer. The model is built in
// process (a few seconds), once per test executable run.
#include "core/torch_api.h"

#include <Eigen/Dense>
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "body/body_model.h"
#include "bodybuild/mesh_ops.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "core/error.h"

using mshape::body::OpenBodyModel;

namespace {

const OpenBodyModel& model() {
  static const OpenBodyModel m = mshape::body::build_open_body_model();
  return m;
}

Eigen::VectorXd unit_beta(int k, double v) {
  Eigen::VectorXd b = Eigen::VectorXd::Zero(10);
  b[k] = v;
  return b;
}

// Writes the model through the npz writer and loads it with the SMPL loader.
const mshape::body::BodyModelData& loaded() {
  static const mshape::body::BodyModelData d = [] {
    const auto path = std::filesystem::temp_directory_path() / "mshape_test_open_body.npz";
    mshape::body::save_open_body_model(path.string(), model());
    auto data = mshape::body::load_body_model(path.string(), 10);
    std::filesystem::remove(path);
    return data;
  }();
  return d;
}

// A few plausible SMPL poses (axis-angle, [72]); rest frame axes: x = body's
// left, y up, z forward. Knee flexion is +x rotation, hip flexion -x, left
// arm down is -z at the shoulder, left elbow flexion -y.
std::vector<std::vector<double>> plausible_poses() {
  auto pose = [](std::initializer_list<std::pair<int, std::array<double, 3>>> rots) {
    std::vector<double> p(72, 0.0);
    for (const auto& [j, r] : rots)
      for (int c = 0; c < 3; ++c) p[3 * j + c] = r[c];
    return p;
  };
  const double d = M_PI / 180;
  return {
      pose({{16, {0, 0, -70 * d}}, {17, {0, 0, 70 * d}}}),  // arms down (A-pose)
      pose({{1, {-35 * d, 0, 0}},
            {4, {45 * d, 0, 0}},
            {2, {20 * d, 0, 0}},
            {5, {10 * d, 0, 0}},
            {16, {0, 0, -65 * d}},
            {17, {0, 0, 65 * d}},
            {18, {0, -30 * d, 0}},
            {19, {0, 30 * d, 0}}}),  // walking
      pose({{1, {-90 * d, 0, 0}},
            {2, {-90 * d, 0, 0}},
            {4, {90 * d, 0, 0}},
            {5, {90 * d, 0, 0}},
            {18, {0, -90 * d, 0}},
            {19, {0, 90 * d, 0}}}),  // sitting, elbows at 90°
      pose({{1, {-100 * d, 0, 0}},
            {4, {120 * d, 0, 0}},
            {3, {20 * d, 0, 0}},
            {18, {0, -120 * d, 0}},
            {19, {0, 120 * d, 0}}}),  // deep flexion
      pose({{16, {0, 0, 60 * d}},
            {17, {0, 0, -60 * d}},
            {12, {15 * d, 0, 0}},
            {15, {0, 30 * d, 0}},
            {6, {0, 0, 15 * d}}}),  // arms raised, head turned
  };
}

}  // namespace

TEST_CASE("open body model mesh is a closed, outward, non-degenerate manifold", "[body][open]") {
  const auto& m = model();
  INFO("V=" << m.num_vertices() << " F=" << m.faces.rows());
  CHECK(m.num_vertices() >= 3000);
  CHECK(m.num_vertices() <= 8000);
  const auto r = mshape::body::check_mesh(m.v_template, m.faces);
  CHECK(r.edge_manifold);
  CHECK(r.consistently_oriented);
  CHECK(r.components == 1);
  CHECK(r.unused_vertices == 0);
  CHECK(r.euler_characteristic == 2);  // a sphere: no handles
  CHECK(r.min_area > 1e-7);            // m^2
  CHECK(r.min_angle_deg > 0.5);
  CHECK(r.volume > 0.04);  // a ~70 kg adult is ~0.07 m^3
  CHECK(r.volume < 0.12);

  // SMPL rest frame: y up, ~1.7 m, sole near -1.15, pelvis joint near the origin.
  const Eigen::MatrixXd& V = m.v_template;
  CHECK(V.col(1).minCoeff() == Approx(-1.15).margin(0.03));
  CHECK(V.col(1).maxCoeff() == Approx(0.55).margin(0.04));
  const Eigen::MatrixXd J = m.rest_joints(Eigen::VectorXd::Zero(10));
  CHECK(J.row(0).norm() < 0.25);
  CHECK(J(16, 0) > 0.1);                        // left shoulder at +x
  CHECK(std::abs(J(20, 1) - J(16, 1)) < 0.01);  // arms horizontal
  CHECK(V.col(2).maxCoeff() > 0.15);            // toes point to +z (facing +z)

  // Stays valid along every direction up to +-3 sigma.
  for (int k = 0; k < m.num_betas(); ++k)
    for (double s : {-3.0, 3.0}) {
      INFO("beta" << k + 1 << " = " << s);
      const Eigen::MatrixXd Vb = m.shaped_vertices(unit_beta(k, s));
      CHECK(mshape::body::signed_volume(Vb, m.faces) > 0.02);
      CHECK(Vb.allFinite());
    }
}

TEST_CASE("open body model joints, regressor, weights and shape space", "[body][open]") {
  const auto& m = model();
  const int V = m.num_vertices();
  // Convex rows.
  CHECK(m.J_regressor.minCoeff() >= 0);
  CHECK(m.weights.minCoeff() >= 0);
  for (int j = 0; j < 24; ++j) CHECK(m.J_regressor.row(j).sum() == Approx(1.0).margin(1e-9));
  CHECK((m.weights.rowwise().sum().array() - 1.0).abs().maxCoeff() < 1e-9);

  // Regressed joints match the anatomical design for the mean body.
  const Eigen::MatrixXd J0 = m.rest_joints(Eigen::VectorXd::Zero(10));
  CHECK((J0 - m.rest_joints_designed).rowwise().norm().maxCoeff() < 0.003);

  // Regressor rows use nearby vertices only; weights only touch the bone of
  // the vertex's part and its kinematic-tree neighbours.
  for (int j = 0; j < 24; ++j)
    for (int v = 0; v < V; ++v)
      if (m.J_regressor(j, v) > 0) CHECK((m.v_template.row(v) - J0.row(j)).norm() < 0.26);
  for (int v = 0; v < V; ++v) {
    const int p = m.part_labels[v];
    for (int j = 0; j < 24; ++j)
      if (m.weights(v, j) > 0) {
        const bool near = j == p || m.parents[p] == j || m.parents[j] == p;
        if (!near) FAIL("vertex " << v << " of part " << p << " weighted by joint " << j);
      }
  }
  // Every part has vertices; SMPL's left is +x.
  for (int j = 0; j < 24; ++j) CHECK((m.part_labels.array() == j).count() > 10);
  CHECK(m.v_template(m.coco_face_vertex_ids[1], 0) > 0);     // left eye on the body's left
  CHECK(m.v_template(m.coco_face_vertex_ids[3], 0) > 0);     // left ear
  CHECK(m.v_template(m.coco_face_vertex_ids[0], 2) > 0.08);  // nose in front

  // Rest joints are inside the mesh for beta in [-3,3] per direction.
  for (int k = 0; k < m.num_betas(); ++k)
    for (double s : {-3.0, 0.0, 3.0}) {
      const Eigen::MatrixXd Vb = m.shaped_vertices(unit_beta(k, s));
      const Eigen::MatrixXd Jb = m.J_regressor * Vb;
      for (int j = 0; j < 24; ++j) {
        INFO("beta" << k + 1 << "=" << s << " joint " << mshape::body::kOpenJointNames[j]);
        CHECK(mshape::body::winding_number(Vb, m.faces, Jb.row(j).transpose()) > 0.5);
      }
    }

  // Shape directions: orthogonal in vertex space, ordered by variance, most
  // of the population's variance; beta1 is stature (+-2 sigma spans adults).
  const Eigen::MatrixXd G = m.shapedirs.transpose() * m.shapedirs;
  for (int a = 0; a < G.rows(); ++a)
    for (int b = 0; b < G.cols(); ++b)
      if (a != b) CHECK(std::abs(G(a, b)) < 1e-8 * std::sqrt(G(a, a) * G(b, b)));
  for (int k = 1; k < G.rows(); ++k) CHECK(G(k, k) <= G(k - 1, k - 1));
  CHECK(m.explained_variance_ratio.sum() > 0.95);
  const double hp = mshape::body::stature(m.shaped_vertices(unit_beta(0, 2)));
  const double hm = mshape::body::stature(m.shaped_vertices(unit_beta(0, -2)));
  CHECK(hp > 1.80);
  CHECK(hp < 1.95);
  CHECK(hm > 1.45);
  CHECK(hm < 1.60);
}

TEST_CASE("open body model round-trips through the SMPL loader and poses plausibly",
          "[body][open]") {
  const auto& m = model();
  const auto& data = loaded();
  REQUIRE(data.num_vertices() == m.num_vertices());
  CHECK(data.part_labels.defined());
  CHECK(data.coco_face_vertex_ids.defined());
  CHECK(data.posedirs.abs().max().item<double>() == 0.0);

  mshape::body::BodyModelOptions opt;
  mshape::body::BodyModel layer(data, opt);
  layer->to(torch::kFloat64);
  const auto poses = plausible_poses();
  const int P = static_cast<int>(poses.size());
  auto pose = torch::zeros({P, 72}, torch::kFloat64);
  for (int i = 0; i < P; ++i)
    for (int c = 0; c < 72; ++c) pose[i][c] = poses[i][c];
  for (double beta_scale : {0.0, 2.0, -2.0}) {
    auto betas = torch::zeros({P, 10}, torch::kFloat64);
    betas.select(1, 0).fill_(beta_scale);
    betas.select(1, 1).fill_(-beta_scale);
    const auto out = layer->forward(betas, pose.slice(1, 3), pose.slice(1, 0, 3));
    REQUIRE(torch::isfinite(out.vertices).all().item<bool>());
    const auto rest = layer->tpose(betas).vertices;
    const auto faces = layer->faces();
    auto edges = torch::cat({faces.index_select(1, torch::tensor({0, 1}, torch::kLong)),
                             faces.index_select(1, torch::tensor({1, 2}, torch::kLong)),
                             faces.index_select(1, torch::tensor({2, 0}, torch::kLong))});
    auto elen = [&](const at::Tensor& v) {
      return (v.index_select(1, edges.select(1, 0)) - v.index_select(1, edges.select(1, 1)))
          .pow(2)
          .sum(-1)
          .sqrt();
    };
    // Edges near the elbows and knees: both ends within 12 cm of one of
    // those joints at rest.
    const auto Jr = layer->tpose(betas).joints;  // [P,24,3]
    const auto idx = torch::tensor({4, 5, 18, 19}, torch::kLong);
    const auto dj = torch::cdist(rest, Jr.index_select(1, idx));      // [P,V,4]
    const auto near_joint = (std::get<0>(dj.min(-1)) < 0.12).all(0);  // [V]
    const auto keep = near_joint.index_select(0, edges.select(1, 0)) &
                      near_joint.index_select(0, edges.select(1, 1));
    const auto keep_ids = keep.nonzero().squeeze(1);
    REQUIRE(keep_ids.size(0) > 500);
    const auto ratio = (elen(out.vertices) / elen(rest)).index_select(1, keep_ids);
    // Bounded edge stretch/compression: rigid parts keep ratio 1; linear blend
    // skinning across a 90-120° elbow or knee stretches the outer side (seen:
    // up to 2.1x) and compresses the inner crease (seen: down to 0.063x at
    // 120° flexion, the known LBS crease collapse without pose correctives);
    // a fold-over or tearing at the joint would show as ratios at ~0 or far
    // above the outer-side stretch of a smooth bend.
    const double max_r = ratio.max().item<double>(), min_r = ratio.min().item<double>();
    INFO("beta scale " << beta_scale << ": edge ratio in [" << min_r << ", " << max_r << "]");
    CHECK(max_r < 2.5);
    CHECK(min_r > 0.05);
    // Volume is preserved to within 10% (LBS loses some at bent joints).
    for (int i = 0; i < P; ++i) {
      Eigen::MatrixXd Vp(m.num_vertices(), 3), Vr(m.num_vertices(), 3);
      auto vp = out.vertices[i].contiguous(), vr = rest[i].contiguous();
      auto ap = vp.accessor<double, 2>(), ar = vr.accessor<double, 2>();
      for (int v = 0; v < m.num_vertices(); ++v)
        for (int c = 0; c < 3; ++c) Vp(v, c) = ap[v][c], Vr(v, c) = ar[v][c];
      const double vol_p = mshape::body::signed_volume(Vp, m.faces);
      const double vol_r = mshape::body::signed_volume(Vr, m.faces);
      INFO("pose " << i);
      CHECK(vol_p == Approx(vol_r).epsilon(0.10));
    }
  }
}

TEST_CASE("open body model builder is deterministic and writes the SMPL npz layout",
          "[body][open]") {
  mshape::body::OpenBodyOptions opt;
  opt.population = 500;
  const auto a = mshape::body::build_open_body_model(opt);
  const auto b = mshape::body::build_open_body_model(opt);
  CHECK(a.v_template == b.v_template);
  CHECK(a.shapedirs == b.shapedirs);
  CHECK(a.faces == b.faces);
  const auto npz = mshape::body::open_body_model_to_npz(a);
  for (const char* key : {"v_template", "shapedirs", "posedirs", "J_regressor", "weights",
                          "kintree_table", "f", "part_labels", "coco_face_vertex_ids"})
    CHECK(npz.count(key) == 1);
  const int64_t V = a.num_vertices();
  CHECK(npz.at("shapedirs").shape == std::vector<int64_t>{V, 3, 10});
  CHECK(npz.at("posedirs").shape == std::vector<int64_t>{V, 3, 207});
  CHECK(npz.at("J_regressor").shape == std::vector<int64_t>{24, V});
  CHECK(npz.at("kintree_table").shape == std::vector<int64_t>{2, 24});

  mshape::body::OpenBodyOptions bad;
  bad.target_vertices = 100;
  CHECK_THROWS_AS(mshape::body::build_open_body_model(bad), mshape::Error);
}

TEST_CASE("mesh ops: marching tetrahedra of a sphere, decimation, winding number", "[body][mesh]") {
  mshape::body::ScalarGrid g;
  g.spacing = 0.1;
  g.nx = g.ny = g.nz = 25;
  g.origin = Eigen::Vector3d::Constant(-1.2);
  g.values.resize(25 * 25 * 25);
  for (int k = 0; k < 25; ++k)
    for (int j = 0; j < 25; ++j)
      for (int i = 0; i < 25; ++i) {
        const Eigen::Vector3d p = g.origin + g.spacing * Eigen::Vector3d(i, j, k);
        g.values[i + 25 * (j + 25 * k)] = static_cast<float>(p.norm() - 1.0);
      }
  auto mesh = mshape::body::marching_tetrahedra(g);
  auto r = mshape::body::check_mesh(mesh.vertices, mesh.faces);
  CHECK(r.edge_manifold);
  CHECK(r.consistently_oriented);
  CHECK(r.euler_characteristic == 2);
  CHECK(r.volume == Approx(4.0 / 3.0 * M_PI).epsilon(0.03));
  mshape::body::DecimateOptions d;
  d.target_vertices = 300;
  d.min_quality = 0.05;
  mesh = mshape::body::decimate_qem(mesh, d);
  mshape::body::improve_by_flips(mesh);
  r = mshape::body::check_mesh(mesh.vertices, mesh.faces);
  CHECK(mesh.num_vertices() <= 310);
  CHECK(mesh.num_vertices() > 250);
  CHECK(r.edge_manifold);
  CHECK(r.consistently_oriented);
  CHECK(r.euler_characteristic == 2);
  CHECK(r.volume == Approx(4.0 / 3.0 * M_PI).epsilon(0.15));
  CHECK(mshape::body::winding_number(mesh.vertices, mesh.faces, Eigen::Vector3d(0.3, 0.2, 0.1)) ==
        Approx(1.0).margin(1e-6));
  CHECK(mshape::body::winding_number(mesh.vertices, mesh.faces, Eigen::Vector3d(1.5, 0, 0)) ==
        Approx(0.0).margin(1e-6));
  const double v0 = r.volume;
  mshape::body::taubin_smooth(mesh, 5);
  CHECK(mshape::body::signed_volume(mesh.vertices, mesh.faces) == Approx(v0).epsilon(0.1));
}
