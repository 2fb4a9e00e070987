// Test-time refinement (refine/refine.h): recovery of a known body from its
// exact 2D joints and silhouette under a perturbed prior, the degenerate and
// bad-prior guards (never diverge, keep the network's answer and say so),
// determinism, the Laplace posterior, and the heatmap target reader.

#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>

#include <opencv2/imgproc.hpp>

#include "body/body_model.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "common/open_body.h"
#include "encoding/proxy.h"
#include "io/config.h"
#include "demo/figures.h"
#include "demo/fit.h"
#include "refine/refine.h"

namespace fs = std::filesystem;
namespace rf = mshape::refine;

namespace {

mshape::body::BodyModel& body_model() { return mshape::test::open_body_model(); }

at::Tensor faces() { return body_model()->faces().to(torch::kInt32).contiguous(); }

struct Truth {
  at::Tensor betas, pose, orient, cam;  // [1,10], [1,69], [1,3], [1,3]
};

Truth truth() {
  Truth t;
  t.betas = torch::zeros({1, 10});
  t.betas[0][0] = 0.8;
  t.betas[0][1] = -0.5;
  t.pose = torch::zeros({1, 69});
  t.pose[0][47] = -1.0;  // left shoulder about z: arm down
  t.pose[0][50] = 1.1;   // right shoulder
  t.pose[0][52] = 0.6;   // left elbow (joint 18) about y
  t.pose[0][9] = 0.5;    // left knee (joint 4) bent
  t.orient = torch::tensor({{0.05f, 0.3f, 0.02f}});
  t.cam = torch::tensor({{0.9f, 0.02f, 0.08f}});
  return t;
}

// The exact evidence of `t` through its weak-perspective camera (the fit
// measure's convention): all 17 joints and the mesh's coverage.
mshape::encoding::Proxy exact_proxy(const Truth& t, int R) {
  torch::NoGradGuard ng;
  const auto b = body_model()->forward(t.betas, t.pose, t.orient);
  const float cam[3] = {t.cam[0][0].item<float>(), t.cam[0][1].item<float>(),
                        t.cam[0][2].item<float>()};
  return mshape::test::exact_proxy(b, cam, R, faces());
}

// A prior centred away from the truth: the network got the arms, the
// orientation, the shape and the camera somewhat wrong.
mshape::model::Distributions perturbed_prior(const Truth& t) {
  mshape::model::Distributions d;
  d.pose_mean = t.pose.clone();
  d.pose_mean[0][47] = -0.6;
  d.pose_mean[0][50] = 0.7;
  d.pose_mean[0][9] = 0.2;
  d.pose_var = torch::full({1, 69}, 0.25f * 0.25f);
  d.shape_mean = t.betas * 0.3;
  d.shape_var = torch::full({1, 10}, 1.0f);
  d.global_orient = t.orient + torch::tensor({{0.0f, -0.2f, 0.0f}});
  d.cam = t.cam * torch::tensor({{0.92f, 1.f, 1.f}}) + torch::tensor({{0.f, 0.04f, -0.03f}});
  return d;
}

mshape::demo::FitMeasure fit_of(const mshape::model::Distributions& d, int64_t i,
                                const mshape::encoding::Proxy& p) {
  torch::NoGradGuard ng;
  const auto b = body_model()->forward(d.shape_mean.slice(0, i, i + 1),
                                       d.pose_mean.slice(0, i, i + 1),
                                       d.global_orient.slice(0, i, i + 1));
  return mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces(), d.cam[i], p);
}
double fit_distance(const mshape::model::Distributions& d, int64_t i,
                    const mshape::encoding::Proxy& p) {
  return fit_of(d, i, p).joint_distance;
}
double fit_iou(const mshape::model::Distributions& d, int64_t i, const mshape::encoding::Proxy& p) {
  return fit_of(d, i, p).silhouette_iou;
}

// The truth, its exact evidence at R² and the perturbed prior: the scene most
// cases below refine.
struct Scene {
  Truth t;
  mshape::encoding::Proxy proxy;
  mshape::model::Distributions prior;
};
Scene scene(int R = 128) {
  Scene sc;
  sc.t = truth();
  sc.proxy = exact_proxy(sc.t, R);
  sc.prior = perturbed_prior(sc.t);
  return sc;
}

// The rows of two distributions stacked ([2,...]).
mshape::model::Distributions cat2(const mshape::model::Distributions& a,
                                  const mshape::model::Distributions& b) {
  mshape::model::Distributions d;
  d.pose_mean = torch::cat({a.pose_mean, b.pose_mean});
  d.pose_var = torch::cat({a.pose_var, b.pose_var});
  d.shape_mean = torch::cat({a.shape_mean, b.shape_mean});
  d.shape_var = torch::cat({a.shape_var, b.shape_var});
  d.global_orient = torch::cat({a.global_orient, b.global_orient});
  d.cam = torch::cat({a.cam, b.cam});
  return d;
}

// Row i of a against row j of b, every field within atol.
bool close_row(const mshape::model::Distributions& a, int64_t i,
               const mshape::model::Distributions& b, int64_t j, double atol) {
  auto c = [&](const at::Tensor& x, const at::Tensor& y) { return x[i].allclose(y[j], 0, atol); };
  return c(a.pose_mean, b.pose_mean) && c(a.pose_var, b.pose_var) &&
         c(a.shape_mean, b.shape_mean) && c(a.shape_var, b.shape_var) &&
         c(a.global_orient, b.global_orient) && c(a.cam, b.cam);
}

bool equal(const mshape::model::Distributions& a, const mshape::model::Distributions& b) {
  return a.pose_mean.equal(b.pose_mean) && a.pose_var.equal(b.pose_var) &&
         a.shape_mean.equal(b.shape_mean) && a.shape_var.equal(b.shape_var) &&
         a.global_orient.equal(b.global_orient) && a.cam.equal(b.cam);
}

}  // namespace

TEST_CASE("refinement fits a perturbed prior to exact evidence", "[refine]") {
  const auto sc = scene();
  const auto& t = sc.t;
  const auto& proxy = sc.proxy;
  const auto& prior = sc.prior;
  rf::RefineOptions opt;
  const auto r = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, opt);
  REQUIRE(r.images.size() == 1);
  CHECK(r.images[0].status == rf::RefineStatus::kRefined);
  CHECK(r.images[0].joints_used == 17);
  CHECK(r.steps > 5);
  const double before = fit_distance(prior, 0, proxy), after = fit_distance(r.refined, 0, proxy);
  INFO("joint distance before " << before << " after " << after << ", IoU "
                                << fit_iou(prior, 0, proxy) << " -> " << fit_iou(r.refined, 0, proxy)
                                << ", steps " << r.steps);
  CHECK(before > 0.03);
  CHECK(after < 0.4 * before);
  CHECK(after < 0.012);
  CHECK(fit_iou(r.refined, 0, proxy) > fit_iou(prior, 0, proxy));
  CHECK(r.images[0].energy_after < r.images[0].energy_before);
  CHECK(r.images[0].joint_rmse_after < r.images[0].joint_rmse_before);
  // The arms moved towards the truth.
  const double e0 = std::abs(prior.pose_mean[0][47].item<double>() - t.pose[0][47].item<double>());
  const double e1 =
      std::abs(r.refined.pose_mean[0][47].item<double>() - t.pose[0][47].item<double>());
  CHECK(e1 < 0.6 * e0);
  // Laplace: the posterior is never wider than the (clamped) prior, and the
  // joint evidence narrows what it sees (the shoulder's swing).
  CHECK((r.refined.pose_var <= prior.pose_var * (1 + 1e-5)).all().item<bool>());
  CHECK(r.refined.pose_var[0][47].item<double>() < 0.8 * prior.pose_var[0][47].item<double>());
  CHECK((r.refined.shape_var <= prior.shape_var * (1 + 1e-5)).all().item<bool>());
  CHECK(torch::isfinite(r.refined.pose_mean).all().item<bool>());

  // Deterministic: the same inputs give the same answer to the bit.
  const auto r2 = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, opt);
  CHECK(equal(r.refined, r2.refined));

  // A Laplace temperature widens the spreads and leaves the answer alone.
  auto warm = opt;
  warm.laplace_temperature = 4 * opt.laplace_temperature;
  const auto r3 = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, warm);
  CHECK(r3.refined.pose_mean.equal(r.refined.pose_mean));
  CHECK(r3.refined.shape_mean.equal(r.refined.shape_mean));
  CHECK((r3.refined.pose_var >= r.refined.pose_var).all().item<bool>());
  CHECK(r3.refined.pose_var[0][47].item<double>() > 1.5 * r.refined.pose_var[0][47].item<double>());
  CHECK((r3.refined.shape_var >= r.refined.shape_var).all().item<bool>());
  warm.laplace_temperature = 0.5;
  CHECK_THROWS_WITH(warm.check(), Catch::Contains("laplace_temperature must be >= 1"));
}

TEST_CASE("refinement through a known pinhole camera fits that camera's evidence", "[refine]") {
  // Joints of the truth projected by the pinhole of refine::Target::focal,
  // written out independently: n = c + (s(xy + t) − c) / (1 + s·z_cam/f).
  const auto t = truth();
  const int R = 128;
  const double f = 1.2, cx = 0.05, cy = -0.03;  // a short lens (80° across the crop), off-centre
  rf::Target target;
  target.resolution = R;
  {
    torch::NoGradGuard ng;
    const auto j = body_model()->forward(t.betas, t.pose, t.orient).coco_joints[0];  // [17,3]
    const double s = t.cam[0][0].item<double>(), tx = t.cam[0][1].item<double>(),
                 ty = t.cam[0][2].item<double>();
    for (int k = 0; k < 17; ++k) {
      const double x = j[k][0].item<double>(), y = -j[k][1].item<double>(),
                   z = -j[k][2].item<double>();  // camera frame: diag(1, −1, −1)
      const double d = 1 + s * z / f;
      const double nx = cx + (s * (x + tx) - cx) / d, ny = cy + (s * (y + ty) - cy) / d;
      target.joints[size_t(2 * k)] = float((nx + 1) * 0.5 * R);
      target.joints[size_t(2 * k + 1)] = float((ny + 1) * 0.5 * R);
      target.weight[size_t(k)] = 1.f;
    }
  }
  rf::RefineOptions opt;
  opt.silhouette_weight = 0;
  // At the truth, the known camera leaves nothing to fit; the weak one does not.
  mshape::model::Distributions exact;
  exact.pose_mean = t.pose;
  exact.pose_var = torch::full({1, 69}, 0.01f);
  exact.shape_mean = t.betas;
  exact.shape_var = torch::full({1, 10}, 0.01f);
  exact.global_orient = t.orient;
  exact.cam = t.cam;
  rf::Target weak = target;
  target.focal = f;
  target.principal = {cx, cy};
  const auto rk = rf::refine_group(*body_model(), exact, {target}, {0}, opt);
  const auto rw = rf::refine_group(*body_model(), exact, {weak}, {0}, opt);
  INFO("rmse at the truth: known camera " << rk.images[0].joint_rmse_before << ", weak "
                                          << rw.images[0].joint_rmse_before);
  CHECK(rk.images[0].joint_rmse_before < 1e-4);
  CHECK(rw.images[0].joint_rmse_before > 5e-3);
  // From a perturbed prior the known camera fits the joints and the
  // orientation better than the weak-perspective fit of the same joints.
  const auto prior = perturbed_prior(t);
  const auto pk = rf::refine_group(*body_model(), prior, {target}, {0}, opt);
  const auto pw = rf::refine_group(*body_model(), prior, {weak}, {0}, opt);
  REQUIRE(pk.images[0].status == rf::RefineStatus::kRefined);
  CHECK(pk.images[0].joint_rmse_after < pw.images[0].joint_rmse_after);
  auto orient_err = [&](const mshape::model::Distributions& d) {
    return (d.global_orient - t.orient).norm().item<double>();
  };
  INFO("orientation error: prior " << orient_err(prior) << ", known " << orient_err(pk.refined)
                                   << ", weak " << orient_err(pw.refined));
  // (17 joints alone leave the orientation ambiguous, so neither need beat the
  // prior's 0.2 rad here; the weak fit turns the body further to explain the
  // foreshortening.)
  CHECK(orient_err(pk.refined) < orient_err(pw.refined));
  // A camera that is not one is refused, naming the target.
  rf::Target bad = target;
  bad.focal = std::nan("");
  CHECK_THROWS_WITH(rf::refine_group(*body_model(), prior, {bad}, {0}, opt),
                    Catch::Contains("target 0 has focal nan"));
  bad.focal = -1;
  CHECK_THROWS_WITH(rf::refine_group(*body_model(), prior, {bad}, {0}, opt),
                    Catch::Contains("expected focal >= 0"));
}

TEST_CASE("noisy evidence is tempered: a second fit with the residual's weight", "[refine]") {
  const int R = 128;
  const auto sc = scene(R);
  const auto& prior = sc.prior;
  rf::RefineOptions plain;
  rf::RefineOptions tempered = plain;
  tempered.noise_reference = 0.01;

  // Exact evidence: the first fit brings the joints within the reference, so
  // T is 1 and there is no second fit: the same answer to the bit.
  const auto clean_target = rf::target_from_proxy(sc.proxy);
  const auto a = rf::refine_group(*body_model(), prior, {clean_target}, {0}, plain);
  const auto b = rf::refine_group(*body_model(), prior, {clean_target}, {0}, tempered);
  REQUIRE(a.images[0].joint_rmse_after < tempered.noise_reference);
  CHECK(b.images[0].status == rf::RefineStatus::kRefined);
  CHECK(equal(a.refined, b.refined));
  CHECK(b.steps == a.steps);
  CHECK(b.images[0].temperature == 1);

  // Joints moved by ±4 % of the crop side (a fixed pattern, no random draw):
  // no body fits them, the residual stays above the reference, and the
  // tempered fit trusts them less. It stays nearer the network's answer in
  // pose and shape, and its Laplace spreads are wider.
  auto noisy = clean_target;
  for (int k = 0; k < 17; ++k) {
    noisy.joints[size_t(2 * k)] += float((k % 2 ? 1 : -1) * 0.04 * R);
    noisy.joints[size_t(2 * k + 1)] += float((k % 3 ? -1 : 1) * 0.04 * R);
  }
  const auto c = rf::refine_group(*body_model(), prior, {noisy}, {0}, plain);
  const auto d = rf::refine_group(*body_model(), prior, {noisy}, {0}, tempered);
  REQUIRE(c.images[0].status == rf::RefineStatus::kRefined);
  REQUIRE(d.images[0].status == rf::RefineStatus::kRefined);
  REQUIRE(c.images[0].joint_rmse_after > 2 * tempered.noise_reference);
  const auto moved = [&](const mshape::model::Distributions& r) {
    return std::make_pair((r.pose_mean - prior.pose_mean).norm().item<double>(),
                          (r.shape_mean - prior.shape_mean).norm().item<double>());
  };
  const auto [pose_c, shape_c] = moved(c.refined);
  const auto [pose_d, shape_d] = moved(d.refined);
  INFO("pose moved " << pose_c << " -> " << pose_d << ", shape " << shape_c << " -> " << shape_d
                     << ", joint rmse " << c.images[0].joint_rmse_after);
  CHECK(pose_d < 0.8 * pose_c);
  CHECK(shape_d < 0.8 * shape_c);
  CHECK((d.refined.pose_var >= c.refined.pose_var * (1 - 1e-5)).all().item<bool>());
  CHECK(d.refined.pose_var.sum().item<double>() > c.refined.pose_var.sum().item<double>());
  const double q = c.images[0].joint_rmse_after / tempered.noise_reference;
  CHECK(d.images[0].temperature == Approx(q * q).epsilon(1e-4));
  CHECK(c.images[0].temperature == 1);

  // Both in one call, as two groups: only the noisy one is fitted again, and
  // each gets the answer it gets alone. In float64, where no rounding is
  // amplified (in float32 Adam's normalised steps turn the batch's rounding
  // differences into ~1e-4 rad over 100 steps).
  {
    struct InDouble {  // the shared body model in float64 for this block
      InDouble() { body_model()->to(torch::kDouble); }
      ~InDouble() { body_model()->to(torch::kFloat); }
    } in_double;
    const auto both = cat2(prior, prior);
    const auto e = rf::refine_group(*body_model(), both, {clean_target, noisy}, {0, 1}, tempered);
    const auto e0 = rf::refine_group(*body_model(), prior, {clean_target}, {0}, tempered);
    const auto e1 = rf::refine_group(*body_model(), prior, {noisy}, {0}, tempered);
    CHECK(e.images[0].temperature == 1);
    CHECK(e.images[1].temperature == Approx(e1.images[0].temperature).epsilon(1e-9));
    CHECK(e1.images[0].temperature > 1);
    CHECK(close_row(e.refined, 0, e0.refined, 0, 1e-9));
    CHECK(close_row(e.refined, 1, e1.refined, 0, 1e-9));
  }

  tempered.noise_reference = -1;
  CHECK_THROWS_WITH(tempered.check(), Catch::Contains("noise_reference must be >= 0"));
}

TEST_CASE("refinement of a group shares one shape", "[refine]") {
  const auto t = truth();
  auto t2 = t;
  t2.orient = torch::tensor({{0.0f, -0.6f, 0.0f}});
  t2.cam = torch::tensor({{0.85f, -0.03f, 0.05f}});
  const int R = 96;
  const auto p1 = exact_proxy(t, R), p2 = exact_proxy(t2, R);
  auto a = perturbed_prior(t), b = perturbed_prior(t2);
  b.shape_mean = b.shape_mean * 1.5;
  auto d = cat2(a, b);
  rf::RefineOptions opt;
  opt.silhouette_weight = 0;  // the joints-only path
  const auto r = rf::refine_group(*body_model(), d,
                                  {rf::target_from_proxy(p1), rf::target_from_proxy(p2)}, {7, 7}, opt);
  CHECK(r.images[0].status == rf::RefineStatus::kRefined);
  CHECK(r.images[1].status == rf::RefineStatus::kRefined);
  CHECK(r.refined.shape_mean[0].equal(r.refined.shape_mean[1]));
  CHECK(r.refined.shape_var[0].equal(r.refined.shape_var[1]));
  CHECK(fit_distance(r.refined, 0, p1) < 0.5 * fit_distance(d, 0, p1));
  CHECK(fit_distance(r.refined, 1, p2) < 0.5 * fit_distance(d, 1, p2));
  // Two groups: each keeps its own shape.
  const auto s = rf::refine_group(*body_model(), d,
                                  {rf::target_from_proxy(p1), rf::target_from_proxy(p2)}, {0, 1}, opt);
  CHECK(!s.refined.shape_mean[0].equal(s.refined.shape_mean[1]));

  // The group's β prior is fused as the caller says (model/combine.h). With
  // β pinned to the prior's mean (w_β huge), the refined shared β is that
  // fusion's mean: the product (default) or the plain mean, which differ
  // once the two images' spreads do.
  d.shape_var = torch::cat({a.shape_var, b.shape_var * 4});
  rf::RefineOptions pinned = opt;
  pinned.shape_prior_weight = 1e12;
  using mshape::model::ShapeCombination;
  for (const ShapeCombination c :
       {ShapeCombination::kPc, ShapeCombination::kMean, ShapeCombination::kPcPrior}) {
    INFO(mshape::enum_name(c));
    const auto want = mshape::model::combine_shapes(c, d.shape_mean, d.shape_var, 2.25);
    const auto u = rf::refine_group(*body_model(), d,
                                    {rf::target_from_proxy(p1), rf::target_from_proxy(p2)}, {0, 0},
                                    pinned, c, 2.25);
    REQUIRE(u.images[0].status == rf::RefineStatus::kRefined);
    CHECK(torch::allclose(u.refined.shape_mean[0], want.mean, 0, 1e-4));
  }
  CHECK(!mshape::model::combine_mean(d.shape_mean, d.shape_var)
             .mean.allclose(mshape::model::combine_product_of_gaussians(d.shape_mean, d.shape_var)
                                .mean,
                            0, 1e-3));
  CHECK_THROWS_WITH(rf::refine_group(*body_model(), d,
                                     {rf::target_from_proxy(p1), rf::target_from_proxy(p2)},
                                     {0, 0}, opt, ShapeCombination::kPcPrior),
                    Catch::Contains("pc_prior needs the network's training prior"));
}

TEST_CASE("refinement never diverges: degenerate evidence and bad priors keep the network's answer",
          "[refine]") {
  const auto t = truth();
  const int R = 64;
  auto proxy = exact_proxy(t, R);
  const auto prior = perturbed_prior(t);
  rf::RefineOptions opt;

  SECTION("one keypoint") {
    proxy.visible.fill(0);
    proxy.visible[0] = 1;
    const auto r = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(r.images[0].status == rf::RefineStatus::kTooFewJoints);
    CHECK(r.images[0].joints_used == 1);
    CHECK(r.images[0].reason.find("1 usable joint") != std::string::npos);
    CHECK(equal(r.refined, prior));
  }
  SECTION("no limbs visible (face only) and an empty mask") {
    proxy.visible.fill(0);
    for (int k = 0; k < 3; ++k) proxy.visible[size_t(k)] = 1;
    std::fill(proxy.data.begin(), proxy.data.end(), 0.f);
    const auto r = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(r.images[0].status == rf::RefineStatus::kTooFewJoints);
    CHECK(equal(r.refined, prior));
  }
  SECTION("a NaN or zero variance") {
    auto bad = prior;
    bad.pose_var = prior.pose_var.clone();
    bad.pose_var[0][5] = std::nanf("");
    auto r = rf::refine_group(*body_model(), bad, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(r.images[0].status == rf::RefineStatus::kInvalidPrior);
    CHECK(r.refined.pose_mean.equal(bad.pose_mean));
    bad.pose_var[0][5] = 0.f;
    r = rf::refine_group(*body_model(), bad, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(r.images[0].status == rf::RefineStatus::kInvalidPrior);
  }
  SECTION("an absurdly wide prior stays bounded") {
    auto wide = prior;
    wide.pose_var = torch::full({1, 69}, 1e6f);
    wide.shape_var = torch::full({1, 10}, 1e6f);
    const auto r = rf::refine_group(*body_model(), wide, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(torch::isfinite(r.refined.pose_mean).all().item<bool>());
    CHECK(torch::isfinite(r.refined.pose_var).all().item<bool>());
    // At most steps · lr whitened units at the clamped σ from the prior.
    const double bound = opt.steps * opt.lr * opt.prior_max_pose_std + 1e-4;
    CHECK((r.refined.pose_mean - wide.pose_mean).abs().max().item<double>() <= bound);
    CHECK((r.refined.pose_var <= opt.prior_max_pose_std * opt.prior_max_pose_std + 1e-5)
              .all()
              .item<bool>());
    CHECK(fit_distance(r.refined, 0, proxy) <= fit_distance(wide, 0, proxy) + 1e-6);
  }
  SECTION("evidence that contradicts everything: a joint far outside the crop") {
    for (int k = 0; k < 17; ++k) proxy.joints[size_t(2 * k)] += 5000;  // all joints absurd
    const auto r = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(torch::isfinite(r.refined.pose_mean).all().item<bool>());
    // Robust kernel: absurd joints are bounded outliers, the prior holds the body.
    CHECK((r.refined.pose_mean - prior.pose_mean).abs().max().item<double>() < 1.0);
  }
  SECTION("a non-finite objective stops its own group only") {
    // Joints ~1e20 px away: finite inputs whose squared residual overflows
    // float32, so this group's energy is not finite from the first step.
    auto absurd = rf::target_from_proxy(proxy);
    for (int k = 0; k < 17; ++k) absurd.joints[size_t(2 * k)] = 1e20f;
    const auto r = rf::refine_group(*body_model(), cat2(prior, prior),
                                    {absurd, rf::target_from_proxy(proxy)}, {0, 1}, opt);
    CHECK(r.images[0].status == rf::RefineStatus::kNoImprovement);
    CHECK_THAT(r.images[0].reason, Catch::Contains("non-finite"));
    CHECK(close_row(r.refined, 0, prior, 0, 0));
    CHECK(r.images[1].status == rf::RefineStatus::kRefined);
    CHECK(fit_distance(r.refined, 1, proxy) < 0.5 * fit_distance(prior, 0, proxy));
  }
  SECTION("no steps") {
    opt.steps = 0;
    const auto r = rf::refine_group(*body_model(), prior, {rf::target_from_proxy(proxy)}, {0}, opt);
    CHECK(equal(r.refined, prior));
  }
}

TEST_CASE("refinement options and inputs are checked", "[refine]") {
  rf::RefineOptions o;
  CHECK_NOTHROW(o.check());
  o.lr = 0;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("lr must be > 0"));
  o = {};
  o.min_joints = 0;
  CHECK_THROWS(o.check());
  const auto t = truth();
  const auto prior = perturbed_prior(t);
  CHECK_THROWS(rf::refine_group(*body_model(), prior, {}, {}, rf::RefineOptions{}));
  CHECK(std::string(rf::status_name(rf::RefineStatus::kTooFewJoints)) == "too_few_joints");
  // eval's preset: the defaults but for its two documented fields.
  const auto ev = rf::evaluation_preset();
  CHECK_NOTHROW(ev.check());
  CHECK(ev.shape_prior_weight == 1.0);
  CHECK(ev.noise_reference == 0.007);
  auto same = ev;
  same.shape_prior_weight = rf::RefineOptions{}.shape_prior_weight;
  same.noise_reference = rf::RefineOptions{}.noise_reference;
  rf::RefineOptions defaults;
  CHECK(mshape::io::resolved_yaml(same) == mshape::io::resolved_yaml(defaults));
}

TEST_CASE("heatmap targets: joints at the drawn peaks, dropped joints unused", "[refine]") {
  const auto t = truth();
  const int R = 64;
  // A proxy drawn by the same function as the training's (encoding::make_proxy).
  cv::Mat sil(R, R, CV_8UC1, cv::Scalar(0));
  cv::rectangle(sil, cv::Rect(20, 10, 24, 44), cv::Scalar(255), cv::FILLED);
  float j[17 * 3];
  for (int k = 0; k < 17; ++k) {
    j[3 * k] = 12.3f + 2.1f * k;
    j[3 * k + 1] = 8.7f + 2.6f * k;
    j[3 * k + 2] = k == 5 ? 0.0f : 0.9f;  // joint 5 below the threshold
  }
  mshape::encoding::CropTransform id;
  id.resolution = R;
  mshape::encoding::ProxyEncoding po;
  po.resolution = R;
  const auto p = mshape::encoding::make_proxy(sil, j, id, po);
  const auto tensor = torch::from_blob(const_cast<float*>(p.data.data()), {18, R, R}).clone();
  const auto tg = rf::target_from_tensor(tensor);
  CHECK(tg.resolution == R);
  CHECK(tg.weight[5] == 0.f);
  for (int k = 0; k < 17; ++k) {
    if (k == 5) continue;
    CHECK(tg.weight[size_t(k)] == 1.f);
    CHECK(std::abs(tg.joints[size_t(2 * k)] - p.joints[size_t(2 * k)]) < 0.15);
    CHECK(std::abs(tg.joints[size_t(2 * k + 1)] - p.joints[size_t(2 * k + 1)]) < 0.15);
  }
  CHECK(tg.silhouette.size() == size_t(R) * R);
  CHECK_THROWS(rf::target_from_tensor(torch::zeros({17, R, R})));
}
