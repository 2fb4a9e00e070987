// Test-time augmentation of pipeline/predictor.h: mirror_prediction's
// convention against the body itself, the views' average, and the Predictor's
// equivariance under mirroring.
#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include "common/test_support.h"
#include "encoding/proxy.h"
#include "eval_fixtures.h"
#include "geometry/projection.h"
#include "geometry/rotation.h"
#include "io/config.h"
#include "pipeline/predictor.h"
#include "synth/pose.h"

namespace p = mshape::pipeline;
namespace t = mshape::pipeline::test;
using Catch::Contains;
using mshape::test::error_of;

namespace {

// A prediction with random means, variances, rotations and cameras.
mshape::model::Prediction random_prediction(int64_t n, uint64_t seed) {
  torch::manual_seed(seed);
  mshape::model::Prediction pr;
  pr.pose_mean = 0.3 * torch::randn({n, 69});
  pr.pose_log_var = torch::randn({n, 69});
  pr.shape_mean = torch::randn({n, 10});
  pr.shape_log_var = torch::randn({n, 10});
  pr.global_raw = 0.8 * torch::randn({n, 3});
  pr.global_rotmat = mshape::geometry::axis_angle_to_matrix(pr.global_raw);
  pr.cam = torch::randn({n, 3});
  return pr;
}

float max_diff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a - b).abs().max().item<float>();
}

}  // namespace

TEST_CASE("mirror_prediction: the mirrored body's joints are the reflected joints, swapped",
          "[pipeline][predictor][tta]") {
  auto body = t::load_body();
  const auto pr = random_prediction(4, 3);
  const auto m = p::mirror_prediction(pr);
  // An involution, bit for bit on the pose and camera.
  const auto mm = p::mirror_prediction(m);
  CHECK(torch::equal(mm.pose_mean, pr.pose_mean));
  CHECK(torch::equal(mm.pose_log_var, pr.pose_log_var));
  CHECK(torch::equal(mm.cam, pr.cam));
  CHECK(max_diff(mm.global_rotmat, pr.global_rotmat) < 1e-6f);
  CHECK(max_diff(m.global_rotmat, mshape::geometry::axis_angle_to_matrix(m.global_raw)) < 1e-5f);
  // The body: joint j of the mirrored answer = M · joint mirror(j) of the original.
  const auto a = body->forward(pr.shape_mean, pr.pose_mean, pr.global_raw).joints;
  const auto b = body->forward(m.shape_mean, m.pose_mean, m.global_raw).joints;
  const auto M = torch::tensor({-1.0f, 1.0f, 1.0f});
  for (int j = 0; j < 24; ++j) {
    INFO("joint " << j);
    CHECK(max_diff(b.select(1, j), a.select(1, mshape::synth::mirror_joint(j)) * M) < 1e-4f);
  }
  // And in the image: the projection's x flips (weak perspective, tx -> -tx).
  const auto ua = mshape::geometry::weak_perspective_project(a, pr.cam);
  const auto ub = mshape::geometry::weak_perspective_project(b, m.cam);
  const int partner = mshape::synth::mirror_joint(5);
  CHECK(max_diff(ub.select(1, 5).select(-1, 0), -ua.select(1, partner).select(-1, 0)) < 1e-4f);
  CHECK(max_diff(ub.select(1, 5).select(-1, 1), ua.select(1, partner).select(-1, 1)) < 1e-4f);
}

TEST_CASE("average_predictions: means, mean variances, chordal mean of the rotations",
          "[pipeline][predictor][tta]") {
  const auto a = random_prediction(3, 5), b = random_prediction(3, 6);
  const auto avg = p::average_predictions({a, b});
  CHECK(max_diff(avg.pose_mean, 0.5 * (a.pose_mean + b.pose_mean)) < 1e-6f);
  CHECK(max_diff(avg.shape_log_var.exp(), 0.5 * (a.shape_log_var.exp() + b.shape_log_var.exp())) <
        1e-4f);
  CHECK(max_diff(avg.cam, 0.5 * (a.cam + b.cam)) < 1e-6f);
  CHECK(max_diff(avg.global_rotmat,
                 mshape::geometry::rotation_mean(torch::stack({a.global_rotmat, b.global_rotmat}, 1))) <
        1e-6f);
  // One view is itself.
  CHECK(torch::equal(p::average_predictions({a}).pose_mean, a.pose_mean));
  CHECK_THAT(error_of([] { p::average_predictions({}); }), Contains("no predictions"));
}

TEST_CASE("Predictor: test-time views; mirrored inputs give mirrored answers",
          "[pipeline][predictor][tta]") {
  torch::manual_seed(2);
  const auto x = torch::rand({5, 18, 32, 32});
  auto make = [](p::TestTimeAugmentation tta) {
    p::PredictorOptions o;
    o.tta = tta;
    return p::Predictor(p::load_model_file(t::model_file(), torch::kCPU), t::load_body(),
                        torch::kCPU, o);
  };
  auto plain = make(p::TestTimeAugmentation::none());
  auto mirrored = make({true, {1.0}});
  auto views6 = make({});
  CHECK(p::TestTimeAugmentation::none().views() == 1);
  CHECK(p::TestTimeAugmentation{}.views() == 6);
  CHECK(p::TestTimeAugmentation{}.describe() == "6 views (zooms 0.93, 1, 1.07, each also mirrored)");
  CHECK(p::TestTimeAugmentation::none().describe() == "one view (the proxy as given)");
  CHECK(p::TestTimeAugmentation::none().single_pass());
  CHECK_FALSE(p::TestTimeAugmentation{false, {1.07}}.single_pass());
  CHECK(p::TestTimeAugmentation{false, {1.07}}.describe() == "1 view (zoom 1.07)");
  CHECK(p::TestTimeAugmentation{true, {1.0}}.describe() == "2 views (zoom 1, also mirrored)");

  // Mirror-only = the average of the plain answer and the mirror image's mapped back.
  const auto xm = mshape::encoding::mirror_proxies(x);
  const auto expect = p::average_predictions(
      {plain.predict(x), p::mirror_prediction(plain.predict(xm))});
  const auto got = mirrored.predict(x);
  CHECK(max_diff(got.pose_mean, expect.pose_mean) < 1e-5f);
  CHECK(max_diff(got.shape_mean, expect.shape_mean) < 1e-5f);
  // Equivariance: with mirror averaging the mirror image's answer is the mirrored answer.
  for (auto* pred : {&mirrored, &views6}) {
    const auto a = pred->predict(x), b = p::mirror_prediction(pred->predict(xm));
    CHECK(max_diff(a.pose_mean, b.pose_mean) < 1e-5f);
    CHECK(max_diff(a.shape_mean, b.shape_mean) < 1e-5f);
    CHECK(max_diff(a.shape_log_var, b.shape_log_var) < 1e-5f);
    CHECK(max_diff(a.global_rotmat, b.global_rotmat) < 1e-5f);
    CHECK(max_diff(a.cam, b.cam) < 1e-5f);
  }
  // Zoomed views change the answer (they are other inputs), but not its shape.
  CHECK(views6.predict(x).pose_mean.sizes() == plain.predict(x).pose_mean.sizes());
  CHECK(max_diff(views6.predict(x).pose_mean, mirrored.predict(x).pose_mean) > 0.0f);

  // Options: checked, with the key.
  p::PredictorOptions bad;
  bad.tta.zooms = {};
  CHECK_THAT(error_of([&] { bad.check(); }), Contains("zooms: needs at least one zoom"));
  bad.tta.zooms = {1.0, 2.5};
  CHECK_THAT(error_of([&] { bad.check(); }), Contains("each zoom must be in [0.5, 2], got 2.5"));
}
