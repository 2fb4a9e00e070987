#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include "body/body_model.h"
#include "testing/random_model.h"
#include "eval/metrics.h"
#include "geometry/rotation.h"
#include "model/head.h"
#include "pipeline/objective.h"

namespace b = mshape::body;
namespace m = mshape::model;
namespace p = mshape::pipeline;

namespace {
b::BodyModel small_body() {
  b::RandomBodyModelOptions ro;
  ro.num_vertices = 400;
  ro.num_faces = 600;
  b::BodyModelOptions bo;
  bo.coco_joints = true;
  auto data = b::random_body_model(ro);
  // A random model has no face keypoints of its own: pick five vertices.
  data.coco_face_vertex_ids = torch::tensor({10, 20, 30, 40, 50}, torch::kInt64);
  return b::BodyModel(data, bo);
}

m::Prediction prediction(int64_t batch, double log_var) {
  m::Prediction pred;
  pred.pose_mean = 0.2 * torch::randn({batch, 69});
  pred.pose_log_var = torch::full({batch, 69}, log_var);
  pred.shape_mean = torch::randn({batch, 10});
  pred.shape_log_var = torch::full({batch, 10}, log_var);
  pred.global_raw = 0.3 * torch::randn({batch, 3});
  pred.global_rotmat = mshape::geometry::axis_angle_to_matrix(pred.global_raw);
  pred.cam = torch::tensor({{0.9f, 0.05f, -0.1f}}).repeat({batch, 1});
  return pred;
}

// Zero pose, shape and γ; random 2D joints in [-1,1], all visible.
p::Targets random_joint_targets(int64_t batch) {
  p::Targets t;
  t.pose = torch::zeros({batch, 69});
  t.betas = torch::zeros({batch, 10});
  t.global_orient = torch::zeros({batch, 3});
  t.joints2d = torch::rand({batch, 17, 2}) * 2 - 1;
  t.visibility = torch::ones({batch, 17});
  return t;
}

// An optional loss term measured on its own (`on`, weight `weight`) against
// the same objective without it (`off`): equal to `expected`, positive, and
// added to the total with its weight.
void check_extra_term(const torch::Tensor& term, const torch::Tensor& expected,
                      const p::LossTerms& off, const p::LossTerms& on, double weight) {
  CHECK(term.item<float>() == Approx(expected.item<float>()).epsilon(1e-5));
  CHECK(term.item<float>() > 0);
  CHECK(on.total.item<float>() ==
        Approx(off.total.item<float>() + weight * term.item<float>()).epsilon(1e-5));
}
}  // namespace

TEST_CASE("objective is ~zero for a confident, exact prediction", "[pipeline][objective]") {
  torch::manual_seed(0);
  auto body = small_body();
  auto pred = prediction(3, -30.0);  // σ ≈ 3e-7: samples equal the mean
  // Targets made from the prediction itself.
  p::Targets t;
  t.pose = pred.pose_mean.clone();
  t.betas = pred.shape_mean.clone();
  t.global_orient = pred.global_raw.clone();
  t.joints2d = p::sample_joints2d(pred, *body, 1).select(1, 0).detach();
  t.visibility = torch::ones({3, 17});
  m::LossOptions lo;
  auto terms = p::compute_objective(pred, t, *body, lo);
  CHECK(terms.j2d.item<float>() < 1e-6f);
  CHECK(terms.glob.item<float>() < 1e-6f);
  // NLL at the mean is Σ (log 2π + log σ²): no squared-error part left.
  const double expected = 79 * (std::log(2 * M_PI) - 30.0);
  CHECK(terms.nll.item<float>() == Approx(expected).epsilon(1e-4));
}

TEST_CASE("objective backpropagates into every predicted quantity", "[pipeline][objective]") {
  torch::manual_seed(1);
  auto body = small_body();
  auto pred = prediction(2, -1.0);
  for (auto* x : {&pred.pose_mean, &pred.pose_log_var, &pred.shape_mean, &pred.shape_log_var,
                  &pred.global_raw, &pred.cam}) {
    x->requires_grad_(true);
  }
  pred.global_rotmat = mshape::geometry::axis_angle_to_matrix(pred.global_raw);
  p::Targets t = random_joint_targets(2);
  t.visibility[0][3] = 0;
  m::LossOptions lo;
  lo.num_samples = 4;
  auto terms = p::compute_objective(pred, t, *body, lo, at::detail::createCPUGenerator(5));
  REQUIRE(std::isfinite(terms.total.item<float>()));
  terms.total.backward();
  for (auto* x : {&pred.pose_mean, &pred.pose_log_var, &pred.shape_mean, &pred.shape_log_var,
                  &pred.global_raw, &pred.cam}) {
    REQUIRE(x->grad().defined());
    CHECK(x->grad().abs().sum().item<float>() > 0);
  }
  // Deterministic given the generator.
  auto again = p::compute_objective(pred, t, *body, lo, at::detail::createCPUGenerator(5));
  CHECK(again.total.item<float>() == terms.total.item<float>());
}

TEST_CASE("vertex-space shape term is the PVE-T-SC of the mean shape", "[pipeline][objective]") {
  torch::manual_seed(2);
  auto body = small_body();
  auto pred = prediction(4, -1.0);
  p::Targets t;
  t.pose = torch::zeros({4, 69});
  t.betas = torch::randn({4, 10});
  t.global_orient = torch::zeros({4, 3});
  t.joints2d = torch::zeros({4, 17, 2});
  t.visibility = torch::ones({4, 17});
  m::LossOptions lo;
  lo.lambda_2d = 0;
  const auto off = p::compute_objective(pred, t, *body, lo);
  CHECK(off.vert.item<float>() == 0.0f);

  lo.lambda_vertex = 0.5;
  pred.shape_mean.requires_grad_(true);
  pred.shape_log_var.requires_grad_(true);
  const auto on = p::compute_objective(pred, t, *body, lo);
  // The term is the validation metric in mm, and enters the total with its weight.
  const auto pve = 1000.0 * mshape::eval::error_sc(body->tpose(pred.shape_mean.detach()).vertices,
                                                   body->tpose(t.betas).vertices)
                                .mean();
  check_extra_term(on.vert, pve, off, on, 0.5);
  // The gradient of the term reaches μβ only (σβ is left to the NLL).
  on.vert.backward();
  CHECK(pred.shape_mean.grad().abs().sum().item<float>() > 0);
  CHECK(!pred.shape_log_var.grad().defined());

  // Zero at the true shape, with a finite gradient there.
  auto exact = pred;
  exact.shape_mean = t.betas.clone().requires_grad_(true);
  const auto at_truth = p::compute_objective(exact, t, *body, lo);
  CHECK(at_truth.vert.item<float>() < 1e-3f);
  at_truth.vert.backward();
  CHECK(torch::isfinite(exact.shape_mean.grad()).all().item<bool>());

  lo.lambda_vertex = -1;
  CHECK_THROWS(lo.check());
}

TEST_CASE("3D joint term is the body-frame MPJPE of the mean", "[pipeline][objective]") {
  torch::manual_seed(4);
  auto body = small_body();
  auto pred = prediction(3, -1.0);
  p::Targets t = random_joint_targets(3);
  t.pose = 0.2 * torch::randn({3, 69});
  t.betas = torch::randn({3, 10});
  t.global_orient = 0.5 * torch::randn({3, 3});
  m::LossOptions lo;
  lo.lambda_2d = 0;
  const auto off = p::compute_objective(pred, t, *body, lo);
  CHECK(off.j3d.item<float>() == 0.0f);

  // body_frame_joints: joints 1..23 minus the root, posed without γ.
  const auto bf = p::body_frame_joints(*body, t.betas, t.pose);
  REQUIRE(bf.sizes() == torch::IntArrayRef({3, 23, 3}));
  const auto full = body->forward(t.betas, t.pose, torch::zeros({3, 3})).joints;
  CHECK(torch::allclose(bf, full.slice(1, 1) - full.slice(1, 0, 1), 1e-5, 1e-6));

  lo.lambda_joints3d = 0.25;
  for (auto* x : {&pred.pose_mean, &pred.pose_log_var, &pred.shape_mean, &pred.shape_log_var,
                  &pred.global_raw, &pred.cam})
    x->requires_grad_(true);
  pred.global_rotmat = mshape::geometry::axis_angle_to_matrix(pred.global_raw);
  const auto on = p::compute_objective(pred, t, *body, lo);
  const auto mine = p::body_frame_joints(*body, pred.shape_mean.detach(), pred.pose_mean.detach());
  const auto expected = 1000.0 * mshape::eval::mean_point_error(mine, bf).mean();
  check_extra_term(on.j3d, expected, off, on, 0.25);
  // Its gradient reaches μθ and μβ only: not σ (the NLL's), not γ̂ (L_glob's)
  // and not the camera.
  on.j3d.backward();
  CHECK(pred.pose_mean.grad().abs().sum().item<float>() > 0);
  CHECK(pred.shape_mean.grad().abs().sum().item<float>() > 0);
  for (auto* x : {&pred.pose_log_var, &pred.shape_log_var, &pred.global_raw, &pred.cam})
    CHECK(!x->grad().defined());

  // The truth's γ does not enter: a rotated target gives the same term.
  auto turned = t;
  turned.global_orient = torch::zeros({3, 3});
  const auto same = p::compute_objective(pred, turned, *body, lo);
  CHECK(same.j3d.item<float>() == Approx(on.j3d.item<float>()).epsilon(1e-6));

  // Zero at the truth, with a finite gradient there.
  auto exact = pred;
  exact.pose_mean = t.pose.clone().requires_grad_(true);
  exact.shape_mean = t.betas.clone().requires_grad_(true);
  const auto at_truth = p::compute_objective(exact, t, *body, lo);
  CHECK(at_truth.j3d.item<float>() < 1e-3f);
  at_truth.j3d.backward();
  CHECK(torch::isfinite(exact.pose_mean.grad()).all().item<bool>());

  lo.lambda_joints3d = -1;
  CHECK_THROWS(lo.check());
}

TEST_CASE("loss.j2d_on=mean reprojects the mean and leaves σ to the NLL", "[pipeline][objective]") {
  torch::manual_seed(3);
  auto body = small_body();
  auto pred = prediction(3, -1.0);
  pred.pose_mean.requires_grad_(true);
  pred.pose_log_var.requires_grad_(true);
  pred.shape_log_var.requires_grad_(true);
  p::Targets t = random_joint_targets(3);
  t.visibility[1][5] = 0;
  m::LossOptions lo;
  lo.j2d_on = m::ReprojectionOn::kMean;
  const auto terms = p::compute_objective(pred, t, *body, lo);
  // The term is Eqn. 8 of the mean's joints, whatever σ is.
  const auto mean_uv = p::mean_joints2d(pred, *body);
  REQUIRE(mean_uv.sizes() == torch::IntArrayRef({3, 1, 17, 2}));
  const auto expected = m::reprojection_loss(mean_uv, t.joints2d, t.visibility).mean();
  CHECK(terms.j2d.item<float>() == Approx(expected.item<float>()).epsilon(1e-6));
  // A confident prediction's samples are its mean: the two settings agree.
  auto sharp = prediction(3, -30.0);
  m::LossOptions on_samples;
  const auto a = p::compute_objective(sharp, t, *body, lo).j2d.item<float>();
  const auto b2 = p::compute_objective(sharp, t, *body, on_samples).j2d.item<float>();
  CHECK(a == Approx(b2).epsilon(1e-4));
  // L_2D's gradient reaches the mean but not the log-variances.
  terms.j2d.backward();
  REQUIRE(pred.pose_mean.grad().defined());
  CHECK(pred.pose_mean.grad().abs().sum().item<float>() > 0);
  CHECK(!pred.pose_log_var.grad().defined());
  CHECK(!pred.shape_log_var.grad().defined());
  // On the samples it does.
  auto pred2 = prediction(3, -1.0);
  pred2.pose_log_var.requires_grad_(true);
  p::compute_objective(pred2, t, *body, on_samples, at::detail::createCPUGenerator(2))
      .j2d.backward();
  REQUIRE(pred2.pose_log_var.grad().defined());
  CHECK(pred2.pose_log_var.grad().abs().sum().item<float>() > 0);
  // The config names (loss.j2d_on: samples | mean); samples is the paper's default.
  CHECK(m::LossOptions().j2d_on == m::ReprojectionOn::kSamples);
  CHECK(mshape::parse_enum<m::ReprojectionOn>("mean", "loss.j2d_on") == m::ReprojectionOn::kMean);
  CHECK(mshape::enum_name(m::ReprojectionOn::kSamples) == std::string("samples"));
  CHECK_THROWS(mshape::parse_enum<m::ReprojectionOn>("average", "loss.j2d_on"));
}
