// The whole evaluation path (evaluators, scoring, grouping, reports) with an
// oracle behind the predictor seam: it returns the ground truth, so every
// error must come out zero, and the mean-shape baseline row must equal a
// computation by hand.

#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "testing/fixtures.h"
#include "data/pw3d.h"
#include "data/ssp3d.h"
#include "csv_reader.h"
#include "eval_fixtures.h"
#include "pipeline/distribution_predictor.h"
#include "pipeline/evaluate.h"
#include "pipeline/predictor.h"
#include "pipeline/synthetic_set.h"

namespace p = mshape::pipeline;
namespace t = mshape::pipeline::test;

namespace {

// Returns the ground truth of the images in the order the evaluation asks
// for them, cycling (the synthetic set's corrupted pass asks for the same
// images again). Its β is certain (variance 1e-6: a posterior that
// exact, so that the product with the prior divided out, which un-shrinks
// means by the prior's share, is exact too); θ has unit variances.
class Oracle : public p::DistributionPredictor {
 public:
  explicit Oracle(p::Distributions truth) : body_(t::load_body()), truth_(std::move(truth)) {
    info_.encoding.resolution = 32;
    info_.num_betas = 10;
    info_.body_model = t::body_file();
    body_->to(device_, torch::kFloat);
  }
  p::Distributions predict_all(const at::Tensor& proxies) override {
    const int64_t n = proxies.size(0);
    const auto idx = (torch::arange(n, torch::kInt64) + cursor_) % truth_.size();
    cursor_ += n;
    p::Distributions d;
    d.shape_mean = truth_.shape_mean.index_select(0, idx);
    d.shape_var = torch::full_like(d.shape_mean, 1e-6);
    d.pose_mean = truth_.pose_mean.index_select(0, idx);
    d.pose_var = torch::ones_like(d.pose_mean);
    d.global_orient = truth_.global_orient.index_select(0, idx);
    d.cam = torch::zeros({n, 3});
    return d;
  }
  const p::ModelInfo& info() const override { return info_; }
  p::ModelSummary summary() const override { return {"", "oracle", 0}; }
  mshape::body::BodyModel& body() override { return body_; }
  const c10::Device& device() const override { return device_; }
  const std::string& body_model_path() const override { return t::body_file(); }
  int64_t rows_given() const { return cursor_; }

 private:
  mshape::body::BodyModel body_;
  p::Distributions truth_;
  p::ModelInfo info_;
  c10::Device device_{c10::kCPU};
  int64_t cursor_ = 0;
};

p::Distributions truth_of(const at::Tensor& betas, const at::Tensor& pose72, bool camera_frame) {
  p::Distributions d;
  d.shape_mean = betas.slice(1, 0, 10).to(torch::kFloat).contiguous();
  d.pose_mean = pose72.slice(1, 3).to(torch::kFloat).contiguous();
  // SSP-3D and 3DPW store the root rotation in the camera frame; predictions
  // are in the body frame and the evaluation flips them (the flip is its own
  // inverse).
  const auto go = pose72.slice(1, 0, 3).to(torch::kFloat64);
  d.global_orient = (camera_frame ? p::camera_frame_orient(go) : go).to(torch::kFloat).contiguous();
  return d;
}

p::EvalOptions options(p::EvalDataset dataset, const std::string& root) {
  return t::small_eval_options(dataset, root);
}

// PVE-T-SC (mm) of the mean shape against betas, by hand: per body, centre
// the β = 0 T-pose, scale it to the true T-pose's RMS radius, move it to its
// centroid, mean vertex distance.
double mean_shape_pve_by_hand(mshape::body::BodyModel& body, const at::Tensor& betas) {
  torch::NoGradGuard ng;
  const auto zero = body->tpose(torch::zeros({1, 10})).vertices[0].to(torch::kFloat64);
  double total = 0;
  for (int64_t b = 0; b < betas.size(0); ++b) {
    const auto tv = body->tpose(betas.slice(0, b, b + 1).to(torch::kFloat)).vertices[0].to(
        torch::kFloat64);
    const int64_t V = tv.size(0);
    const auto* T = tv.contiguous().data_ptr<double>();
    const auto zc = zero.contiguous();
    const auto* Z = zc.data_ptr<double>();
    double mt[3] = {0, 0, 0}, mz[3] = {0, 0, 0};
    for (int64_t v = 0; v < V; ++v)
      for (int a = 0; a < 3; ++a) {
        mt[a] += T[3 * v + a] / double(V);
        mz[a] += Z[3 * v + a] / double(V);
      }
    double rt = 0, rz = 0;
    for (int64_t v = 0; v < V; ++v)
      for (int a = 0; a < 3; ++a) {
        rt += std::pow(T[3 * v + a] - mt[a], 2) / double(V);
        rz += std::pow(Z[3 * v + a] - mz[a], 2) / double(V);
      }
    const double s = std::sqrt(rt) / std::sqrt(rz);
    double e = 0;
    for (int64_t v = 0; v < V; ++v) {
      double d2 = 0;
      for (int a = 0; a < 3; ++a) d2 += std::pow((Z[3 * v + a] - mz[a]) * s + mt[a] - T[3 * v + a], 2);
      e += std::sqrt(d2) / double(V);
    }
    total += 1000.0 * e;
  }
  return total / double(betas.size(0));
}

// Every column whose header ends in `suffix` reads 0.000 on every row.
void check_csv_zero(const std::string& path, const std::string& suffix) {
  const auto rows = t::read_csv(path);
  REQUIRE(rows.size() >= 2);
  int columns = 0;
  for (size_t c = 0; c < rows[0].size(); ++c) {
    const auto& h = rows[0][c];
    if (h.size() < suffix.size() || h.compare(h.size() - suffix.size(), suffix.size(), suffix))
      continue;
    ++columns;
    for (size_t r = 1; r < rows.size(); ++r) {
      INFO(path << " column " << h << " row " << r);
      CHECK(rows[r][c] == "0.000");
    }
  }
  CHECK(columns > 0);
}

constexpr double kZero = 5e-4;  // mm or degrees: prints as 0.000

}  // namespace

TEST_CASE("eval synthetic with an oracle predictor: every error is 0.000", "[pipeline][evaluate][oracle]") {
  t::TempDir dir;
  auto o = options(p::EvalDataset::kSynthetic, dir.sub("set"));
  {
    auto body = t::load_body();
    p::SyntheticSetOptions so = o.synthetic;
    so.synth.num_betas = 10;
    p::write_synthetic_set(o.data_root, so, body, t::body_file());
  }
  const auto set = p::load_synthetic_set(o.data_root);
  const int64_t N = set.num_images();
  Oracle oracle(truth_of(set.betas.repeat_interleave(p::kNumViews, 0),
                         set.poses.reshape({N, 72}), false));
  const auto r = p::run_evaluation(o, dir.sub("out"), oracle);
  CHECK(oracle.rows_given() == 2 * N);  // clean, then corrupted
  const auto& table = r.results.at("table1_pve_t_sc_mm");
  REQUIRE(table.size() == 11);
  for (size_t i = 0; i + 1 < table.size(); ++i) {
    INFO(table.at(i).at("key").get<std::string>());
    CHECK(table.at(i).at("clean").get<double>() < kZero);
    CHECK(table.at(i).at("corrupted").get<double>() < kZero);
  }
  // The mean-shape row does not depend on the predictor: as computed by hand.
  const auto& base = table.at(10);
  REQUIRE(base.at("key").get<std::string>() == "mean_shape/-");
  auto body = t::load_body();
  const double hand = mean_shape_pve_by_hand(body, set.betas);
  CHECK(hand > 1.0);
  CHECK(base.at("clean").get<double>() == Approx(hand).epsilon(1e-4));
  CHECK(base.at("corrupted").get<double>() == Approx(hand).epsilon(1e-4));
  const auto& pose = r.results.at("pose_single");
  REQUIRE(pose.size() == 2);
  for (size_t i = 0; i < pose.size(); ++i)
    for (const char* k : {"mpjpe_sc_mm", "pa_mpjpe_mm", "orient_median_deg", "orient_mean_deg"}) {
      INFO(k);
      CHECK(pose.at(i).at(k).get<double>() < kZero);
    }
  // The truth is at the centre of every predicted interval.
  const auto& cal = r.results.at("calibration");
  for (size_t i = 0; i < cal.size(); ++i) CHECK(cal.at(i).at("within_1sigma").get<double>() == 1.0);
  // R² of an exact prediction is 1.
  const auto& comp = r.results.at("shape_components");
  for (size_t i = 0; i < comp.size(); ++i) {
    CHECK(comp.at(i).at("rmse_single").get<double>() < 1e-5);
    CHECK(comp.at(i).at("r2_single").get<double>() == Approx(1.0).margin(1e-6));
  }
  check_csv_zero(dir.sub("out/per_sample.csv"), "_mm");
  check_csv_zero(dir.sub("out/per_sample.csv"), "_deg");
  CHECK(r.results.at("model").at("kind").get<std::string>() == "oracle");
}

TEST_CASE("eval ssp3d and 3dpw with an oracle predictor: every error is 0.000",
          "[pipeline][evaluate][oracle]") {
  t::TempDir dir;
  {
    auto body = t::load_body();
    mshape::data::Ssp3dFixtureOptions fo;
    fo.images_per_subject = {3, 4};
    fo.seed = 4;
    fo.write_images = false;
    mshape::data::write_ssp3d_fixture(dir.sub("ssp3d"), body, fo);
  }
  auto o = options(p::EvalDataset::kSsp3d, dir.sub("ssp3d"));
  const auto d = mshape::data::load_ssp3d([&] {
    mshape::data::Ssp3dOptions so;
    so.root = o.data_root;
    return so;
  }());
  Oracle oracle(truth_of(d.shapes, d.poses, true));
  const auto r = p::run_evaluation(o, dir.sub("out_ssp3d"), oracle);
  CHECK(oracle.rows_given() == d.size());
  CHECK(r.results.at("single_pve_t_sc_mm").get<double>() < kZero);
  CHECK(r.results.at("single_pve_pa_mm").get<double>() < kZero);
  const auto& table = r.results.at("table2_pve_t_sc_mm");
  REQUIRE(table.size() == 9);
  for (size_t i = 0; i < table.size(); ++i)
    CHECK(table.at(i).at("pve_t_sc_mm").get<double>() < kZero);
  check_csv_zero(dir.sub("out_ssp3d/per_sample.csv"), "_mm");
  check_csv_zero(dir.sub("out_ssp3d/groups.csv"), "_mm");

  auto body = t::load_body();
  mshape::data::Pw3dFixtureOptions po;
  po.num_samples = 5;
  po.seed = 2;
  const auto fx = mshape::data::write_pw3d_fixture(dir.sub("pw3d"), body, po);
  auto o3 = options(p::EvalDataset::k3dpw, fx.root);
  o3.pw3d.regressor = fx.regressor_path;
  const auto d3 = mshape::data::load_pw3d([&] {
    mshape::data::Pw3dOptions lo;
    lo.image_root = fx.root;
    return lo;
  }());
  Oracle oracle3(truth_of(d3.shape, d3.pose, true));
  const auto r3 = p::run_evaluation(o3, dir.sub("out_pw3d"), oracle3);
  CHECK(oracle3.rows_given() == 5);
  CHECK(r3.results.at("table5").at("mpjpe_sc_mm").get<double>() < kZero);
  CHECK(r3.results.at("table5").at("mpjpe_pa_mm").get<double>() < kZero);
  check_csv_zero(dir.sub("out_pw3d/per_sample.csv"), "_mm");
}
