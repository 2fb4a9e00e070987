#include "core/torch_api.h"
#include <torch/autograd.h>
#include <torch/cuda.h>
#include <catch2/catch.hpp>

#include <unistd.h>
#include <filesystem>
#include <string>

#include "../geometry/gradcheck.h"
#include "body/blend_gemm.h"
#include "body/body_model.h"
#include "body/lbs.h"
#include "body/model_data.h"
#include "testing/random_model.h"
#include "body/skin_grad.h"
#include "body/skin_kernel.h"
#include "common/test_support.h"
#include "core/error.h"
#include "geometry/rotation.h"
#include "io/npy.h"

namespace b = mshape::body;
namespace fs = std::filesystem;
using mshape::test::gradcheck_error;

namespace {

// Computed by smplx's lbs() (tests/fixtures/smpl_lbs/README.md says how).
const std::string kReference =
    std::string(MSHAPE_SOURCE_DIR) + "/tests/fixtures/smpl_lbs/smpl_lbs_vectors.npz";
const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

double max_abs(const torch::Tensor& t) { return t.abs().max().item<double>(); }
double rel_err(const torch::Tensor& a, const torch::Tensor& ref) {
  return max_abs(a - ref) / max_abs(ref);
}

struct Reference {
  mshape::io::Npz npz;
  torch::Tensor betas, pose, vertices, joints, grad_weights, grad_pose, grad_betas;
  Reference() : npz(mshape::io::load_npz(kReference)) {
    auto get = [&](const char* k) { return mshape::io::npz_tensor(npz, k, kReference); };
    betas = get("test_betas");
    pose = get("test_pose");
    vertices = get("test_vertices");
    joints = get("test_joints");
    grad_weights = get("test_grad_weights");
    grad_pose = get("test_grad_pose");
    grad_betas = get("test_grad_betas");
  }
};

const Reference& reference() {
  static Reference r;
  return r;
}

b::BodyModelOptions no_coco(bool fused = true) {
  b::BodyModelOptions o;
  o.coco_joints = false;
  o.fused_kernels = fused;
  return o;
}

using mshape::test::TempDir;

// The reference model's arrays, for writing modified copies.
mshape::io::Npz model_arrays() {
  mshape::io::Npz out;
  for (const char* k :
       {"v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f"})
    out[k] = reference().npz.at(k);
  return out;
}

mshape::io::NpyArray arr(const torch::Tensor& t) {
  return mshape::io::NpyArray::from_tensor(t.contiguous());
}

// The reference model in float64 without COCO joints, as the smplx comparisons need it.
b::BodyModel reference_model_f64(bool fused) {
  b::BodyModel model(b::load_body_model(kReference), no_coco(fused));
  model->to(torch::kFloat64);
  return model;
}

}  // namespace

TEST_CASE("BodyModel matches smplx lbs() in float64", "[body]") {
  const auto& ref = reference();
  for (bool fused : {true, false}) {
    INFO("fused kernels " << fused);
    b::BodyModel model = reference_model_f64(fused);
    auto out = model(ref.betas, ref.pose.narrow(1, 3, 69), ref.pose.narrow(1, 0, 3));
    CHECK(out.vertices.sizes() == torch::IntArrayRef({6, 600, 3}));
    CHECK(out.joints.sizes() == torch::IntArrayRef({6, 24, 3}));
    CHECK(rel_err(out.vertices, ref.vertices) < 1e-6);
    CHECK(rel_err(out.joints, ref.joints) < 1e-6);
    CHECK(!out.coco_joints.defined());
  }
}

TEST_CASE("lbs() free function matches the reference", "[body]") {
  const auto& ref = reference();
  auto d = b::load_body_model(kReference);
  std::vector<int64_t> parents(d.parents.data_ptr<int64_t>(), d.parents.data_ptr<int64_t>() + 24);
  for (bool fused : {true, false}) {
    auto out = b::lbs(ref.betas, ref.pose, d.v_template, d.shapedirs, d.posedirs, d.J_regressor,
                      parents, d.weights, fused);
    CHECK(rel_err(out.vertices, ref.vertices) < 1e-6);
    CHECK(rel_err(out.joints, ref.joints) < 1e-6);
  }
}

TEST_CASE("BodyModel matches the reference in float32 to 1e-4 m", "[body]") {
  const auto& ref = reference();
  b::BodyModel model(b::load_body_model(kReference), no_coco());
  CHECK(model->dtype() == torch::kFloat32);
  auto pose = ref.pose.to(torch::kFloat32);
  auto out = model(ref.betas.to(torch::kFloat32), pose.narrow(1, 3, 69), pose.narrow(1, 0, 3));
  CHECK(out.vertices.scalar_type() == torch::kFloat32);
  CHECK(max_abs(out.vertices.to(torch::kFloat64) - ref.vertices) < 1e-4);
  CHECK(max_abs(out.joints.to(torch::kFloat64) - ref.joints) < 1e-4);
}

TEST_CASE("BodyModel gradients match the reference", "[body]") {
  const auto& ref = reference();
  for (bool fused : {true, false}) {
    INFO("fused kernels " << fused);
    b::BodyModel model = reference_model_f64(fused);
    auto betas = ref.betas.clone().requires_grad_(true);
    auto body_pose = ref.pose.narrow(1, 3, 69).clone().requires_grad_(true);
    auto orient = ref.pose.narrow(1, 0, 3).clone().requires_grad_(true);
    auto out = model(betas, body_pose, orient);
    (ref.grad_weights * out.vertices).sum().backward();
    auto grad_pose = torch::cat({orient.grad(), body_pose.grad()}, 1);
    CHECK(rel_err(grad_pose, ref.grad_pose) < 1e-5);
    CHECK(rel_err(betas.grad(), ref.grad_betas) < 1e-5);
    // Also row by row: the rest pose, near-pi and near-zero rows each match.
    for (int64_t i = 0; i < 6; ++i) {
      INFO("row " << i);
      CHECK(rel_err(grad_pose[i], ref.grad_pose[i]) < 1e-5);
    }
  }
}

TEST_CASE("BodyModel passes finite-difference gradient checks", "[body]") {
  b::RandomBodyModelOptions ro;
  ro.num_vertices = 40;
  ro.num_faces = 20;
  ro.num_betas = 4;
  auto data = b::random_body_model(ro);
  data.coco_face_vertex_ids = torch::tensor({1, 5, 9, 13, 17}, torch::kInt64);
  auto gen = at::detail::createCPUGenerator(3);
  auto betas = torch::randn({2, 4}, gen, kF64);
  auto body_pose = torch::randn({2, 69}, gen, kF64) * 0.5;
  auto orient = torch::randn({2, 3}, gen, kF64);
  auto transl = torch::randn({2, 3}, gen, kF64);
  auto extra = torch::rand({2, 40}, gen, kF64);
  for (bool fused : {true, false}) {
    INFO("fused kernels " << fused);
    b::BodyModelOptions o;
    o.num_betas = 4;
    o.fused_kernels = fused;
    b::BodyModel model(data, o, std::vector<torch::Tensor>{extra});
    model->to(torch::kFloat64);
    auto full = [&](const std::vector<torch::Tensor>& x) {
      auto out = model(x[0], x[1], x[2], x[3]);
      return torch::cat({out.vertices.flatten(1), out.joints.flatten(1), out.coco_joints.flatten(1),
                         out.extra_joints[0].flatten(1)},
                        1);
    };
    CHECK(gradcheck_error(full, {betas, body_pose, orient, transl}) <= 1.0);
    auto joints_only = [&](const std::vector<torch::Tensor>& x) {
      auto out = model->forward_joints(x[0], x[1], x[2], x[3]);
      return torch::cat(
          {out.joints.flatten(1), out.coco_joints.flatten(1), out.extra_joints[0].flatten(1)}, 1);
    };
    CHECK(gradcheck_error(joints_only, {betas, body_pose, orient, transl}) <= 1.0);
  }
}

TEST_CASE("fused CPU kernels equal the plain torch ops, values and gradients", "[body]") {
  auto gen = at::detail::createCPUGenerator(5);
  std::vector<int64_t> parents(b::kSmplParents.begin(), b::kSmplParents.end());
  auto rot = torch::randn({5, 24, 3}, gen, kF64);
  auto joints = torch::randn({5, 24, 3}, gen, kF64);
  auto weights = torch::rand({30, 24}, gen, kF64);
  auto vp = torch::randn({5, 30, 3}, gen, kF64);
  auto gw_a = torch::randn({5, 24, 3, 4}, gen, kF64);
  auto gw_p = torch::randn({5, 24, 3}, gen, kF64);
  auto gw_v = torch::randn({5, 30, 3}, gen, kF64);
  std::vector<std::vector<torch::Tensor>> results;
  for (bool fused : {true, false}) {
    auto r = rot.clone().requires_grad_(true);
    auto j = joints.clone().requires_grad_(true);
    auto v = vp.clone().requires_grad_(true);
    auto rm = mshape::geometry::axis_angle_to_matrix(r);
    auto chain = b::rigid_transform(rm, j, parents, fused);
    auto verts = b::skin_vertices(weights, chain.rel_transforms, v, fused);
    ((chain.rel_transforms * gw_a).sum() + (chain.posed_joints * gw_p).sum() + (verts * gw_v).sum())
        .backward();
    results.push_back(
        {chain.rel_transforms, chain.posed_joints, verts, r.grad(), j.grad(), v.grad()});
  }
  for (size_t k = 0; k < results[0].size(); ++k) {
    INFO("tensor " << k);
    CHECK(max_abs(results[0][k] - results[1][k]) < 1e-12);
  }
  // Without gradients the fused skinning takes its own (T-free) kernel; sparse
  // weights (zeros skipped) too.
  {
    torch::NoGradGuard ng;
    auto a = b::rigid_transform(mshape::geometry::axis_angle_to_matrix(rot), joints, parents)
                 .rel_transforms;
    auto sparse_w = weights * (weights > 0.7).to(torch::kFloat64);
    for (const auto& w : {weights, sparse_w}) {
      CHECK(max_abs(b::skin_vertices(w, a, vp, true) - b::skin_vertices(w, a, vp, false)) < 1e-12);
      auto w32 = w.to(torch::kFloat32);
      auto a32 = a.to(torch::kFloat32);
      auto vp32 = vp.to(torch::kFloat32);
      CHECK(max_abs(b::skin_vertices(w32, a32, vp32, true) -
                    b::skin_vertices(w32, a32, vp32, false)) < 1e-4);
    }
  }
  // Only one of the chain outputs used: the other's gradient is treated as zero.
  auto r = rot.clone().requires_grad_(true);
  auto chain = b::rigid_transform(mshape::geometry::axis_angle_to_matrix(r), joints, parents, true);
  chain.posed_joints.sum().backward();
  auto r2 = rot.clone().requires_grad_(true);
  auto chain2 =
      b::rigid_transform(mshape::geometry::axis_angle_to_matrix(r2), joints, parents, false);
  chain2.posed_joints.sum().backward();
  CHECK(max_abs(r.grad() - r2.grad()) < 1e-12);
}

TEST_CASE("joints-only path equals the full path", "[body]") {
  const auto& ref = reference();
  auto data = b::load_body_model(kReference);
  data.coco_face_vertex_ids = torch::tensor({11, 222, 333, 444, 555}, torch::kInt64);
  // A sparse extra regressor (like H36M's): 3 joints over a few vertices.
  auto extra = torch::zeros({3, 600}, kF64);
  extra[0][7] = 0.5;
  extra[0][8] = 0.5;
  extra[1][100] = 1.0;
  extra[2][599] = 0.25;
  extra[2][300] = 0.75;
  b::BodyModel model(data, b::BodyModelOptions{}, std::vector<torch::Tensor>{extra});
  CHECK(model->keypoint_vertex_ids().numel() == 10);
  model->to(torch::kFloat64);
  auto transl = torch::randn({6, 3}, kF64);
  auto betas = ref.betas.clone().requires_grad_(true);
  auto body_pose = ref.pose.narrow(1, 3, 69).clone().requires_grad_(true);
  auto orient = ref.pose.narrow(1, 0, 3).clone().requires_grad_(true);
  auto full = model(betas, body_pose, orient, transl);
  auto fast = model->forward_joints(betas, body_pose, orient, transl);
  CHECK(!fast.vertices.defined());
  REQUIRE(full.coco_joints.sizes() == torch::IntArrayRef({6, 17, 3}));
  CHECK(max_abs(full.joints - fast.joints) < 1e-12);
  CHECK(max_abs(full.coco_joints - fast.coco_joints) < 1e-12);
  REQUIRE(fast.extra_joints.size() == 1);
  CHECK(max_abs(full.extra_joints[0] - fast.extra_joints[0]) < 1e-12);
  // COCO layout: face keypoints are the vertices, the rest chain joints.
  CHECK(max_abs(full.coco_joints.select(1, 1) - full.vertices.select(1, 222)) == 0.0);
  CHECK(max_abs(full.coco_joints.select(1, 5) - full.joints.select(1, 16)) == 0.0);
  CHECK(max_abs(full.coco_joints.select(1, 16) - full.joints.select(1, 8)) == 0.0);
  // Translation moves everything.
  auto untrans = model(ref.betas, ref.pose.narrow(1, 3, 69), ref.pose.narrow(1, 0, 3));
  CHECK(max_abs(full.vertices - untrans.vertices - transl.unsqueeze(1)) < 1e-12);
  // Gradients agree too.
  auto w = torch::randn({6, 17, 3}, kF64);
  auto g_full = torch::autograd::grad({(full.coco_joints * w).sum()}, {betas, body_pose, orient});
  auto g_fast = torch::autograd::grad({(fast.coco_joints * w).sum()}, {betas, body_pose, orient});
  for (size_t k = 0; k < 3; ++k) CHECK(max_abs(g_full[k] - g_fast[k]) < 1e-12);
}

TEST_CASE("T-pose forward equals the zero-pose forward", "[body]") {
  const auto& ref = reference();
  auto data = b::load_body_model(kReference);
  data.coco_face_vertex_ids = torch::tensor({1, 2, 3, 4, 5}, torch::kInt64);
  b::BodyModel model(data, b::BodyModelOptions{});
  model->to(torch::kFloat64);
  auto t = model->tpose(ref.betas);
  auto z = model(ref.betas, torch::zeros({6, 69}, kF64), torch::zeros({6, 3}, kF64));
  CHECK(max_abs(t.vertices - z.vertices) < 1e-12);
  CHECK(max_abs(t.joints - z.joints) < 1e-12);
  CHECK(max_abs(t.coco_joints - z.coco_joints) < 1e-12);
  // Row 0 of the reference is the rest pose.
  CHECK(rel_err(t.vertices[0], ref.vertices[0]) < 1e-6);
}

TEST_CASE("dtype and device moves keep the float64 master precision", "[body]") {
  const auto& ref = reference();
  b::BodyModel model(b::load_body_model(kReference), no_coco());
  model->to(torch::kFloat32);
  model->to(torch::kFloat64);  // re-derived from the float64 master, not from float32
  CHECK(model->dtype() == torch::kFloat64);
  CHECK(model->faces().scalar_type() == torch::kInt64);
  auto out = model(ref.betas, ref.pose.narrow(1, 3, 69), ref.pose.narrow(1, 0, 3));
  CHECK(rel_err(out.vertices, ref.vertices) < 1e-6);
  model->to(torch::Device(torch::kCPU));
  CHECK(model->device().is_cpu());
  // Buffers are registered (state_dict-visible).
  bool found = false;
  for (const auto& item : model->named_buffers()) found = found || item.key() == "blend_dirs";
  CHECK(found);
  CHECK_THROWS_WITH(
      model(ref.betas.to(torch::kFloat32), ref.pose.narrow(1, 3, 69), ref.pose.narrow(1, 0, 3)),
      Catch::Contains("'betas'") && Catch::Contains("Double"));
  CHECK_THROWS_WITH(model(ref.betas, ref.pose, ref.pose.narrow(1, 0, 3)),
                    Catch::Contains("'body_pose' must be [B,69]"));
  if (torch::cuda::is_available()) {
    model->to(torch::Device(torch::kCUDA));
    auto cuda = torch::Device(torch::kCUDA);
    auto o = model(ref.betas.to(cuda), ref.pose.narrow(1, 3, 69).to(cuda),
                   ref.pose.narrow(1, 0, 3).to(cuda));
    CHECK(rel_err(o.vertices.cpu(), ref.vertices) < 1e-6);
  }
}

TEST_CASE("pose blend shapes are skipped when all zero", "[body]") {
  b::RandomBodyModelOptions ro;
  ro.num_vertices = 50;
  ro.pose_blendshapes = false;
  auto data = b::random_body_model(ro);
  b::BodyModel model(data, no_coco());
  CHECK(!model->has_pose_blendshapes());
  auto with = data;
  with.posedirs = torch::zeros_like(data.posedirs);
  with.posedirs[3][1][7] = 1e-300;  // not all zero: the general path
  b::BodyModel model2(with, no_coco());
  CHECK(model2->has_pose_blendshapes());
  model->to(torch::kFloat64);
  model2->to(torch::kFloat64);
  auto betas = torch::randn({3, 10}, kF64);
  auto pose = torch::randn({3, 69}, kF64);
  auto orient = torch::randn({3, 3}, kF64);
  CHECK(max_abs(model(betas, pose, orient).vertices - model2(betas, pose, orient).vertices) <
        1e-12);
}

TEST_CASE("SMPL-size model uses the official COCO face vertex ids", "[body]") {
  auto data = b::random_body_model();  // V = 6890, no coco key
  REQUIRE(b::has_coco_face_vertex_ids(data));
  auto ids = b::resolve_coco_face_vertex_ids(data);
  CHECK(ids.equal(torch::tensor({332, 2800, 6260, 583, 4071}, torch::kInt64)));
  b::BodyModel model(data, b::BodyModelOptions{});
  auto betas = torch::randn({2, 10});
  auto out = model(betas, torch::randn({2, 69}) * 0.2, torch::randn({2, 3}));
  CHECK(max_abs(out.coco_joints.select(1, 0) - out.vertices.select(1, 332)) == 0.0);
  CHECK(max_abs(out.coco_joints.select(1, 4) - out.vertices.select(1, 4071)) == 0.0);
  auto fast = model->forward_joints(betas, torch::zeros({2, 69}), torch::zeros({2, 3}));
  auto slow = model(betas, torch::zeros({2, 69}), torch::zeros({2, 3}));
  CHECK(max_abs(fast.coco_joints - slow.coco_joints) < 1e-5);
}

TEST_CASE("loader: kintree root, 300-beta slicing, dtypes, optional keys, save round trip",
          "[body]") {
  TempDir tmp;
  const auto& ref = reference();
  auto base = b::load_body_model(kReference);
  CHECK(base.parents[0].item<int64_t>() == -1);
  CHECK(base.parents[23].item<int64_t>() == 21);
  CHECK(base.num_betas() == 10);
  CHECK(base.v_template.scalar_type() == torch::kFloat64);

  SECTION("kintree root -1 and int32") {
    auto npz = model_arrays();
    auto k = npz.at("kintree_table").tensor().clone();
    k[0][0] = -1;
    npz["kintree_table"] = arr(k.to(torch::kInt32));
    mshape::io::save_npz(tmp.sub("m.npz"), npz);
    auto d = b::load_body_model(tmp.sub("m.npz"));
    CHECK(d.parents.equal(base.parents));
  }
  SECTION("300 shape components sliced to num_betas") {
    auto npz = model_arrays();
    auto sd = torch::cat({npz.at("shapedirs").tensor(), torch::randn({600, 3, 290})}, 2);
    npz["shapedirs"] = arr(sd);
    mshape::io::save_npz(tmp.sub("m.npz"), npz);
    auto d = b::load_body_model(tmp.sub("m.npz"));
    CHECK(d.num_betas() == 10);
    CHECK(d.shapedirs.equal(base.shapedirs));
    CHECK(b::load_body_model(tmp.sub("m.npz"), 300).num_betas() == 300);
    CHECK_THROWS_WITH(
        b::load_body_model(tmp.sub("m.npz"), 301),
        Catch::Contains("m.npz") && Catch::Contains("'shapedirs'") && Catch::Contains("300"));
  }
  SECTION("float64 file gives the same model and the same outputs") {
    auto npz = model_arrays();
    for (const char* k : {"v_template", "shapedirs", "posedirs", "J_regressor", "weights"})
      npz[k] = arr(npz.at(k).tensor().to(torch::kFloat64));
    mshape::io::save_npz(tmp.sub("m64.npz"), npz, true);
    auto d = b::load_body_model(tmp.sub("m64.npz"));
    CHECK(d.v_template.equal(base.v_template));
    CHECK(d.posedirs.equal(base.posedirs));
  }
  SECTION("optional keys") {
    auto npz = model_arrays();
    npz["part_labels"] = arr(torch::arange(600, torch::kInt64) % 24);
    npz["coco_face_vertex_ids"] = arr(torch::tensor({5, 4, 3, 2, 1}, torch::kInt32));
    mshape::io::save_npz(tmp.sub("m.npz"), npz);
    auto d = b::load_body_model(tmp.sub("m.npz"));
    REQUIRE(d.part_labels.defined());
    CHECK(d.part_labels[25].item<int64_t>() == 1);
    CHECK(b::resolve_part_labels(d).equal(d.part_labels));
    CHECK(b::resolve_coco_face_vertex_ids(d).equal(torch::tensor({5, 4, 3, 2, 1}, torch::kInt64)));
    // Without part labels: argmax of the skinning weights.
    CHECK(b::resolve_part_labels(base).equal(base.weights.argmax(1)));
  }
  SECTION("COCO joints requested on a non-SMPL model without face ids") {
    CHECK(!b::has_coco_face_vertex_ids(base));
    CHECK_THROWS_WITH(b::BodyModel(base, b::BodyModelOptions{}),
                      Catch::Contains("smpl_lbs_vectors.npz") &&
                          Catch::Contains("coco_face_vertex_ids") && Catch::Contains("V=600"));
    b::BodyModelOptions opt;
    opt.model_path = kReference;
    CHECK_THROWS_WITH(b::BodyModel(opt), Catch::Contains("coco_face_vertex_ids"));
    opt.coco_joints = false;
    CHECK_NOTHROW(b::BodyModel(opt));
  }
  SECTION("save_body_model round trip") {
    auto d = base;
    d.part_labels = torch::arange(600, torch::kInt64) % 24;
    d.coco_face_vertex_ids = torch::tensor({9, 8, 7, 6, 5}, torch::kInt64);
    b::save_body_model(tmp.sub("saved.npz"), d);
    auto raw = mshape::io::load_npz(tmp.sub("saved.npz"));
    CHECK(raw.at("kintree_table").tensor()[0][0].item<int64_t>() == int64_t{4294967295});
    CHECK(raw.at("shapedirs").shape == std::vector<int64_t>({600, 3, 10}));
    auto e = b::load_body_model(tmp.sub("saved.npz"));
    for (auto [x, y] : {std::pair{&d.v_template, &e.v_template},
                        {&d.shapedirs, &e.shapedirs},
                        {&d.posedirs, &e.posedirs},
                        {&d.J_regressor, &e.J_regressor},
                        {&d.weights, &e.weights},
                        {&d.parents, &e.parents},
                        {&d.faces, &e.faces},
                        {&d.part_labels, &e.part_labels},
                        {&d.coco_face_vertex_ids, &e.coco_face_vertex_ids}})
      CHECK(x->equal(*y));
    b::save_body_model(tmp.sub("saved32.npz"), d, /*as_float32=*/true);
    CHECK(mshape::io::load_npz(tmp.sub("saved32.npz")).at("weights").dtype ==
          mshape::io::DType::kFloat32);
    // The reloaded model gives the reference results.
    b::BodyModel model(e, b::BodyModelOptions{});
    model->to(torch::kFloat64);
    auto out = model(ref.betas, ref.pose.narrow(1, 3, 69), ref.pose.narrow(1, 0, 3));
    CHECK(rel_err(out.vertices, ref.vertices) < 1e-6);
  }
  SECTION("extra regressor from .npy") {
    auto r = torch::rand({17, 600}, kF64);
    mshape::io::save_npy(tmp.sub("reg.npy"), arr(r));
    mshape::io::save_npy(tmp.sub("bad.npy"), arr(torch::rand({17, 599}, kF64)));
    CHECK(b::load_joint_regressor(tmp.sub("reg.npy"), 600).equal(r));
    CHECK_THROWS_WITH(b::load_joint_regressor(tmp.sub("bad.npy"), 600),
                      Catch::Contains("bad.npy") && Catch::Contains("[J,V] with V=600") &&
                          Catch::Contains("[17,599]"));
    b::BodyModelOptions opt;
    opt.model_path = kReference;
    opt.coco_joints = false;
    opt.extra_regressors = {tmp.sub("reg.npy")};
    b::BodyModel model(opt);
    model->to(torch::kFloat64);
    auto out = model(ref.betas, ref.pose.narrow(1, 3, 69), ref.pose.narrow(1, 0, 3));
    REQUIRE(out.extra_joints.size() == 1);
    CHECK(max_abs(out.extra_joints[0] - torch::matmul(r, out.vertices)) < 1e-12);
  }
}

TEST_CASE("loader errors name the file and the key", "[body]") {
  TempDir tmp;
  auto write = [&](mshape::io::Npz npz) {
    const auto p = tmp.sub("broken.npz");
    mshape::io::save_npz(p, npz);
    return p;
  };
  auto expect = [&](mshape::io::Npz npz, const std::vector<std::string>& parts) {
    const auto p = write(std::move(npz));
    try {
      b::load_body_model(p);
      FAIL("no error");
    } catch (const mshape::Error& e) {
      const std::string msg = e.what();
      INFO(msg);
      CHECK(msg.find("broken.npz") != std::string::npos);
      CHECK(msg.find('\n') == std::string::npos);
      for (const auto& s : parts) CHECK(msg.find(s) != std::string::npos);
    }
  };
  for (const char* key :
       {"v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f"}) {
    INFO("missing " << key);
    auto npz = model_arrays();
    npz.erase(key);
    expect(npz, {std::string("'") + key + "'"});
  }
  auto npz = model_arrays();
  npz["weights"] = arr(torch::rand({600, 23}));
  expect(npz, {"'weights'", "[V,24]", "V=600", "[600,23]"});
  npz = model_arrays();
  npz["posedirs"] = arr(torch::rand({600, 3, 200}));
  expect(npz, {"'posedirs'", "[V,3,207]", "[600,3,200]"});
  npz = model_arrays();
  npz["J_regressor"] = arr(torch::rand({24, 601}));
  expect(npz, {"'J_regressor'", "[24,V]", "[24,601]"});
  npz = model_arrays();
  npz["shapedirs"] = arr(torch::rand({600, 10}));
  expect(npz, {"'shapedirs'", "[V,3,NB]", "[600,10]"});
  npz = model_arrays();
  npz["v_template"] = arr(torch::rand({600, 2}));
  expect(npz, {"'v_template'", "[V,3]", "[600,2]"});
  npz = model_arrays();
  npz["kintree_table"] = arr(torch::zeros({2, 23}, torch::kInt64));
  expect(npz, {"'kintree_table'", "[2,24]"});
  npz = model_arrays();
  {
    auto k = npz.at("kintree_table").tensor().clone();
    k[0][5] = 7;  // a parent after its child
    npz["kintree_table"] = arr(k);
  }
  expect(npz, {"'kintree_table'", "joint 5"});
  npz = model_arrays();
  {
    auto k = npz.at("kintree_table").tensor().clone();
    k[0][0] = 3;
    npz["kintree_table"] = arr(k);
  }
  expect(npz, {"'kintree_table'", "root"});
  npz = model_arrays();
  npz["f"] = arr(torch::full({4, 3}, 600, torch::kInt64));
  expect(npz, {"'f'", "[0,600)"});
  npz = model_arrays();
  npz["weights"] = arr(torch::zeros({600, 24}, torch::kInt64));
  expect(npz, {"'weights'", "float"});
  npz = model_arrays();
  npz["part_labels"] = arr(torch::full({600}, 24, torch::kInt64));
  expect(npz, {"'part_labels'", "[0,24)"});
  npz = model_arrays();
  npz["coco_face_vertex_ids"] = arr(torch::zeros({4}, torch::kInt64));
  expect(npz, {"'coco_face_vertex_ids'", "[5]"});
}

TEST_CASE("blend-shape kernel equals addmm: values, gradients, batch and column tails", "[body]") {
  torch::manual_seed(5);
  // Column counts around the panel widths (16, 48) and the backward's
  // 256-row chunks; K around its 24-column blocks.
  for (auto [n, k] : {std::pair<int64_t, int64_t>{48, 217}, {100, 217}, {300, 25}, {17, 8},
                      {20670, 217}}) {
    INFO("N " << n << ", K " << k);
    auto dirs = torch::randn({n, k}) * 0.01;
    auto tmpl = torch::randn({n});
    auto packed = b::pack_blend_dirs(dirs);
    if (!packed.defined()) {
      WARN("no AVX-512F or AVX2+FMA on this CPU: blend_shapes uses addmm only");
    }
    for (int64_t batch : {int64_t(1), int64_t(5), int64_t(7), int64_t(8), int64_t(33)}) {
      INFO("B " << batch);
      auto c = torch::randn({batch, k}).requires_grad_(true);
      auto c_ref = c.detach().clone().requires_grad_(true);
      auto out = b::blend_shapes(tmpl, c, dirs, packed);
      auto ref = torch::addmm(tmpl.view({1, -1}), c_ref, dirs.t());
      REQUIRE(out.sizes() == ref.sizes());
      CHECK((out - ref).abs().max().item<double>() < 1e-5);
      auto g = torch::randn({batch, n});
      (out * g).sum().backward();
      (ref * g).sum().backward();
      CHECK((c.grad() - c_ref.grad()).abs().max().item<double>() < 1e-4);
    }
  }
  // float64 and shape errors take the torch path / fail with the shapes named.
  auto d64 = torch::randn({50, 12}, torch::kFloat64);
  auto c64 = torch::randn({3, 12}, torch::kFloat64);
  auto t64 = torch::zeros({50}, torch::kFloat64);
  CHECK(!b::pack_blend_dirs(d64).defined());
  CHECK(torch::allclose(b::blend_shapes(t64, c64, d64, {}), c64.mm(d64.t())));
  CHECK_THROWS_WITH(b::blend_shapes(t64, torch::zeros({3, 11}, torch::kFloat64), d64, {}),
                    Catch::Contains("blend_shapes"));
}

TEST_CASE("AVX-512 skinning kernel equals float64 LBS: vertex and batch tails, sparse, NaN",
          "[body]") {
  if (!b::skin_avx512_available()) {
    WARN("no AVX-512F on this CPU: skin_vertices uses the portable loop only");
    return;
  }
  auto gen = at::detail::createCPUGenerator(11);
  std::vector<int64_t> parents(b::kSmplParents.begin(), b::kSmplParents.end());
  torch::NoGradGuard ng;
  for (int64_t nv : {int64_t(1), int64_t(15), int64_t(16), int64_t(17), int64_t(100)}) {
    for (int64_t batch : {int64_t(1), int64_t(2), int64_t(7), int64_t(32)}) {
      INFO("V " << nv << ", B " << batch);
      auto rot = mshape::geometry::axis_angle_to_matrix(torch::randn({batch, 24, 3}, gen, kF64));
      auto a =
          b::rigid_transform(rot, torch::randn({batch, 24, 3}, gen, kF64), parents).rel_transforms;
      auto w = torch::rand({nv, 24}, gen, kF64);
      // Sparse like SMPL: most joints inactive, and joint 5 off on every vertex.
      w = w * (w > 0.8).to(kF64);
      w.select(1, 5).zero_();
      auto vp = torch::randn({batch, nv, 3}, gen, kF64);
      auto ref = b::skin_vertices(w, a, vp, false);
      auto f = [](const torch::Tensor& x) { return x.to(torch::kFloat32).contiguous(); };
      auto wf = f(w), af = f(a.reshape({batch, 24, 12}).transpose(0, 1)), vf = f(vp);
      auto out = torch::full({batch, nv, 3}, 7.0f);
      b::skin_avx512(wf.data_ptr<float>(), af.data_ptr<float>(), vf.data_ptr<float>(), nv, 24,
                     batch, out.data_ptr<float>());
      CHECK(max_abs(out.to(kF64) - ref) < 1e-4);
      // The public entry point takes the kernel for float32 without gradients.
      CHECK(max_abs(b::skin_vertices(wf, f(a), vf, true).to(kF64) - ref) < 1e-4);
    }
  }
  // A NaN weight reaches only its own vertex.
  auto a = b::rigid_transform(torch::eye(3).expand({2, 24, 3, 3}).contiguous(),
                              torch::randn({2, 24, 3}), parents)
               .rel_transforms;
  auto w = torch::full({20, 24}, 1.0f / 24);
  w[17][3] = std::numeric_limits<float>::quiet_NaN();
  auto out = b::skin_vertices(w, a, torch::randn({2, 20, 3}), true);
  CHECK(torch::isnan(out.select(1, 17)).all().item<bool>());
  CHECK(torch::isfinite(out.narrow(1, 0, 17)).all().item<bool>());
  CHECK(torch::isfinite(out.narrow(1, 18, 2)).all().item<bool>());
}

TEST_CASE("fused skinning with gradients equals autograd of the plain ops: SIMD blocks, tails",
          "[body]") {
  auto gen = at::detail::createCPUGenerator(13);
  const int64_t nj = 24;
  if (!b::skin_avx2_available()) WARN("no AVX2+FMA on this CPU: only the portable loop is tested");
  for (int64_t nv : {int64_t(1), int64_t(7), int64_t(8), int64_t(9), int64_t(100)}) {
    for (int64_t batch : {int64_t(1), int64_t(3), int64_t(8), int64_t(9)}) {
      INFO("V " << nv << ", B " << batch);
      auto w = torch::rand({nv, nj}, gen, kF64);
      w = w * (w > 0.6).to(kF64);  // sparse, joint 5 off everywhere
      w.select(1, 5).zero_();
      auto a = torch::randn({batch, nj, 3, 4}, gen, kF64).requires_grad_(true);
      auto vp = torch::randn({batch, nv, 3}, gen, kF64).requires_grad_(true);
      auto g = torch::randn({batch, nv, 3}, gen, kF64);
      auto ref = b::skin_vertices(w, a, vp, false);
      auto grads = torch::autograd::grad({(ref * g).sum()}, {a, vp});
      // float64, portable loop: to rounding.
      {
        auto out = torch::empty_like(vp);
        auto ga = torch::empty_like(a);
        auto gvp = torch::empty_like(vp);
        auto ad = a.detach().contiguous(), vd = vp.detach().contiguous();
        b::skin_forward(w.data_ptr<double>(), ad.data_ptr<double>(), vd.data_ptr<double>(), nv,
                        nj, batch, out.data_ptr<double>());
        b::skin_backward(w.data_ptr<double>(), ad.data_ptr<double>(), vd.data_ptr<double>(),
                         g.data_ptr<double>(), nv, nj, batch, ga.data_ptr<double>(),
                         gvp.data_ptr<double>());
        CHECK(max_abs(out - ref) < 1e-12);
        CHECK(max_abs(ga - grads[0]) < 1e-12);
        CHECK(max_abs(gvp - grads[1]) < 1e-12);
      }
      // float32, SIMD blocks and the portable loop.
      auto f = [](const torch::Tensor& x) { return x.detach().to(torch::kFloat32).contiguous(); };
      auto wf = f(w), af = f(a), vf = f(vp), gf = f(g);
      for (bool simd : {true, false}) {
        INFO("simd " << simd);
        auto out = torch::full({batch, nv, 3}, 7.0f);
        auto ga = torch::full({batch, nj, 3, 4}, 7.0f);
        auto gvp = torch::full({batch, nv, 3}, 7.0f);
        b::skin_forward(wf.data_ptr<float>(), af.data_ptr<float>(), vf.data_ptr<float>(), nv, nj,
                        batch, out.data_ptr<float>(), simd);
        b::skin_backward(wf.data_ptr<float>(), af.data_ptr<float>(), vf.data_ptr<float>(),
                         gf.data_ptr<float>(), nv, nj, batch, ga.data_ptr<float>(),
                         gvp.data_ptr<float>(), simd);
        CHECK(max_abs(out.to(kF64) - ref) < 1e-4);
        CHECK(max_abs(ga.to(kF64) - grads[0]) < 1e-4 * std::max(1.0, max_abs(grads[0])));
        CHECK(max_abs(gvp.to(kF64) - grads[1]) < 1e-4);
        // Without gvp only ga is written.
        auto ga2 = torch::full({batch, nj, 3, 4}, 7.0f);
        b::skin_backward(wf.data_ptr<float>(), af.data_ptr<float>(), vf.data_ptr<float>(),
                         gf.data_ptr<float>(), nv, nj, batch, ga2.data_ptr<float>(), nullptr,
                         simd);
        CHECK(max_abs(ga2 - ga) == 0.0);
      }
      // The public entry point in float32 with autograd takes the fused kernels.
      auto a32 = f(a).requires_grad_(true), v32 = f(vp).requires_grad_(true);
      auto out32 = b::skin_vertices(wf, a32, v32, true);
      (out32 * gf).sum().backward();
      CHECK(max_abs(out32.detach().to(kF64) - ref) < 1e-4);
      CHECK(max_abs(a32.grad().to(kF64) - grads[0]) < 1e-4 * std::max(1.0, max_abs(grads[0])));
      CHECK(max_abs(v32.grad().to(kF64) - grads[1]) < 1e-4);
    }
  }
  // A NaN weight reaches only its own vertex's output and gradient.
  auto w = torch::full({20, nj}, 1.0f / nj);
  w[17][3] = std::numeric_limits<float>::quiet_NaN();
  auto a = torch::randn({2, nj, 3, 4}).requires_grad_(true);
  auto vp = torch::randn({2, 20, 3}).requires_grad_(true);
  auto out = b::skin_vertices(w, a, vp, true);
  out.sum().backward();
  CHECK(torch::isnan(out.select(1, 17)).all().item<bool>());
  CHECK(torch::isfinite(out.narrow(1, 0, 17)).all().item<bool>());
  CHECK(torch::isnan(vp.grad().select(1, 17)).all().item<bool>());
  CHECK(torch::isfinite(vp.grad().narrow(1, 0, 17)).all().item<bool>());
}
