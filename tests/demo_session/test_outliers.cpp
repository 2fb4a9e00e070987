// The outlier-view test (model::flag_outliers, demo.outlier_threshold) with
// the committed default checkpoint: renders of one body plus one render of a
// very different body, through the demo session (files front end), must flag
// the odd body. A hidden test case, "[.outlier_stats]", measures how the
// statistic behaves on the default checkpoint's real predictions (the
// figures in docs/demo.md):
//   build/tests/tests_demo_session "[.outlier_stats]"
#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "core/random.h"
#include "demo/samples.h"
#include "demo/session.h"
#include "io/config.h"
#include "common/process_temp_dir.h"
#include "io/json_file.h"
#include "model/combine.h"
#include "pipeline/model_file.h"
#include "pipeline/predictor.h"
#include "pipeline/synthetic_set.h"
#include "proxy/front_end.h"

namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  return mshape::test::process_temp_dir("mshape_test_outliers", name);
}

std::string default_checkpoint() {
  return (fs::path(MSHAPE_SOURCE_DIR) / mshape::demo::kDefaultCheckpoint).string();
}

// The open body model the default checkpoint was trained with (setup builds
// the same file into data/body_models; built here so the test needs no setup).
const std::string& body_path() {
  static const std::string p = [] {
    const auto path = (temp_dir("body") / "open.npz").string();
    mshape::body::save_open_body_model(path, mshape::body::build_open_body_model());
    return path;
  }();
  return p;
}

mshape::body::BodyModel& body_model() {
  static mshape::body::BodyModel m(mshape::body::load_body_model(body_path(), 10),
                                   mshape::body::BodyModelOptions());
  return m;
}

// Far from the sample subject (0.6, -0.4, 0.8, 0.5, 0, ...) in the components
// the default checkpoint recovers best (docs/training.md, R² per component).
const std::array<float, 10> kOddBetas = {-2.5f, 2.5f, -2.5f, -2.0f, 0, 0, 0, 0, 0, 0};

}  // namespace

TEST_CASE("demo session, default checkpoint: the render of a different body is flagged",
          "[demo][outliers]") {
  REQUIRE(fs::exists(default_checkpoint()));
  const auto dir = temp_dir("group");
  auto renders = mshape::demo::render_sample_group(*body_model());
  mshape::demo::SampleOptions odd;
  odd.betas = kOddBetas;
  auto other = mshape::demo::render_sample_group(*body_model(), odd);
  other[0].name = "zz_odd_front";
  renders.push_back(other[0]);
  mshape::demo::write_sample_group((dir / "group").string(), renders);
  auto run = [&](const std::string& out, std::vector<std::string> sets) {
    mshape::demo::DemoConfig cfg;
    sets.insert(
        sets.end(),
        {"checkpoint=" + default_checkpoint(), "body_model=" + body_path(), "runtime.threads=2",
         "demo.uncertainty_samples=10", "demo.view_size=128", "front_end.type=files",
         "front_end.files.keypoints=" + (dir / "group/annotations/keypoints.json").string(),
         "front_end.files.masks=" + (dir / "group/masks").string()});
    mshape::io::load_config(cfg, "", sets);
    mshape::demo::DemoSession session(cfg);
    return session.run({(dir / "group").string()}, (dir / out).string());
  };
  const auto res = run("out", {});
  REQUIRE(res.usable == 5);
  for (size_t i = 0; i < res.outlier_chi2.size(); ++i)
    UNSCOPED_INFO("image " << i << " chi2 " << res.outlier_chi2[i]);
  REQUIRE(res.outliers.size() == 1);
  CHECK(fs::path(res.outliers[0]).stem() == "zz_odd_front");
  CHECK(res.fused == 4);
  const auto j = mshape::io::load_json_file((dir / "out" / "results.json").string());
  CHECK(j.at("images").at(4).at("outlier").get<bool>());
  CHECK_FALSE(j.at("images").at(4).at("fused").get<bool>());
  CHECK_FALSE(j.at("images").at(0).at("outlier").get<bool>());

  // --set demo.keep_outliers=true: reported, and fused anyway.
  const auto kept = run("out_keep", {"demo.keep_outliers=true"});
  CHECK(kept.outliers.size() == 1);
  CHECK(kept.fused == 5);
  // A threshold above its χ²: nothing flagged.
  const double above = res.outlier_chi2[4] * 1.01;
  const auto high = run("out_high", {"demo.outlier_threshold=" + std::to_string(above)});
  CHECK(high.outliers.empty());
}

namespace {

// Proxies of renders as the files front end builds them (exact masks and
// keypoints, COCO visibility -> confidence 1).
at::Tensor proxies_of(const std::vector<mshape::demo::SampleRender>& rs,
                      const mshape::encoding::ProxyEncoding& po) {
  std::vector<mshape::encoding::Proxy> ps;
  for (const auto& r : rs) {
    std::array<float, 51> kp = r.joints;
    for (int k = 0; k < 17; ++k) kp[3 * k + 2] = kp[3 * k + 2] > 0 ? 1.f : 0.f;
    ps.push_back(mshape::proxy::build_proxy(r.mask, 0.5, kp, 0.2, 4, po, {}, r.name).proxy);
  }
  return mshape::encoding::stack_proxies(ps);
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, size_t(q * double(v.size())))];
}

// One-body groups of G images ([M*G] rows, group-major): per-image χ², and
// for each threshold the fraction of groups in which anything is flagged.
// `swapped`: the same groups with image 0 of group m taken from group m+1
// (another body), and the fraction in which exactly that image is flagged.
void report(const char* name, const at::Tensor& mean, const at::Tensor& var, int64_t G) {
  const int64_t M = mean.size(0) / G;
  const std::vector<double> thresholds = {18.31, 23.21, 29.59, 50, 100, 150, 200, 300};
  std::vector<double> chi2, odd_chi2;
  std::vector<int> false_alarm(thresholds.size()), hit(thresholds.size());
  for (int64_t m = 0; m < M; ++m) {
    const auto mu = mean.slice(0, m * G, (m + 1) * G), v = var.slice(0, m * G, (m + 1) * G);
    const auto c = mshape::model::leave_one_out_chi2(mu, v);
    for (int64_t i = 0; i < G; ++i) chi2.push_back(c[i].item<double>());
    const int64_t o = ((m + 1) % M) * G;
    auto mu2 = mu.clone(), v2 = v.clone();
    mu2[0] = mean[o];
    v2[0] = var[o];
    odd_chi2.push_back(mshape::model::leave_one_out_chi2(mu2, v2)[0].item<double>());
    for (size_t t = 0; t < thresholds.size(); ++t) {
      false_alarm[t] += mshape::model::flag_outliers(mu, v, thresholds[t]).num_outliers() > 0;
      const auto f = mshape::model::flag_outliers(mu2, v2, thresholds[t]);
      hit[t] += f.num_outliers() == 1 && f.outlier[0].item<bool>();
    }
  }
  std::printf(
      "%s: %lld groups of %lld; per-image chi2 (dof 10) median %.1f, 90%% %.1f, 95%% %.1f, "
      "99%% %.1f, max %.1f; swapped-in other body median %.1f, 10%% %.1f\n",
      name, (long long)M, (long long)G, quantile(chi2, 0.5), quantile(chi2, 0.9),
      quantile(chi2, 0.95), quantile(chi2, 0.99), quantile(chi2, 1.0), quantile(odd_chi2, 0.5),
      quantile(odd_chi2, 0.1));
  for (size_t t = 0; t < thresholds.size(); ++t)
    std::printf(
        "  threshold %6.1f: groups with a false alarm %5.1f %%, other body flagged %5.1f %%\n",
        thresholds[t], 100.0 * false_alarm[t] / double(M), 100.0 * hit[t] / double(M));
}

}  // namespace

TEST_CASE("outlier statistics of the default checkpoint (measurement, docs/demo.md)",
          "[.outlier_stats]") {
  torch::set_num_threads(2);
  auto model = mshape::pipeline::load_model_file(default_checkpoint(), torch::kCPU);
  const auto po = model.info.encoding;
  mshape::pipeline::Predictor predictor(std::move(model), body_model(), torch::kCPU);
  // 1. Renders as data/samples (four views and poses) of M bodies, β ~ N(0, 1).
  {
    const int M = 60;
    mshape::Rng rng(7, mshape::stream_id("outlier_stats"), 0);
    std::vector<mshape::demo::SampleRender> all;
    for (int m = 0; m < M; ++m) {
      mshape::demo::SampleOptions so;
      for (int k = 0; k < 10; ++k) so.betas[size_t(k)] = k < 4 ? float(rng.normal()) : 0.f;
      for (auto& r : mshape::demo::render_sample_group(*body_model(), so)) all.push_back(r);
    }
    const auto d = predictor.predict_all(proxies_of(all, po));
    report("renders (data/samples views), beta_0..3 ~ N(0,1)", d.shape_mean, d.shape_var, 4);
    // The sample subject and the odd body of the test above.
    mshape::demo::SampleOptions odd;
    odd.betas = kOddBetas;
    auto g = mshape::demo::render_sample_group(*body_model());
    g.push_back(mshape::demo::render_sample_group(*body_model(), odd)[0]);
    const auto e = predictor.predict_all(proxies_of(g, po));
    const auto c4 =
        mshape::model::leave_one_out_chi2(e.shape_mean.slice(0, 0, 4), e.shape_var.slice(0, 0, 4));
    const auto c5 = mshape::model::leave_one_out_chi2(e.shape_mean, e.shape_var);
    std::printf(
        "sample subject, 4 renders: chi2 %.1f %.1f %.1f %.1f; with the odd body: %.1f %.1f "
        "%.1f %.1f | odd %.1f\n",
        c4[0].item<double>(), c4[1].item<double>(), c4[2].item<double>(), c4[3].item<double>(),
        c5[0].item<double>(), c5[1].item<double>(), c5[2].item<double>(), c5[3].item<double>(),
        c5[4].item<double>());
    // How different must the odd body be? Its front view against the four
    // sample renders, β = sample + t·(−1, 1, −1, −1, 0, ...).
    std::printf("odd front view at sample + t*(-1,1,-1,-1,0..):");
    for (float t : {0.5f, 1.f, 1.5f, 2.f, 2.5f, 3.f, 4.f}) {
      mshape::demo::SampleOptions so;
      const float dir[4] = {-1, 1, -1, -1};
      for (int k = 0; k < 4; ++k) so.betas[size_t(k)] += t * dir[k];
      auto h = mshape::demo::render_sample_group(*body_model());
      h.push_back(mshape::demo::render_sample_group(*body_model(), so)[0]);
      const auto f = predictor.predict_all(proxies_of(h, po));
      std::printf(" t=%.1f: %.1f", double(t),
                  mshape::model::leave_one_out_chi2(f.shape_mean, f.shape_var)[4].item<double>());
    }
    std::printf("\n");
  }
  // 2. The paper's synthetic evaluation set (pipeline/synthetic_set.h): random
  // poses and cameras, four views per body, clean and corrupted.
  {
    mshape::pipeline::SyntheticSetOptions so;
    so.num_bodies = 150;
    so.threads = 2;
    const auto dir = temp_dir("synthetic");
    mshape::pipeline::write_synthetic_set(dir.string(), so, body_model());
    const auto set = mshape::pipeline::load_synthetic_set(dir.string());
    for (int variant = 0; variant < 2; ++variant) {
      const auto d = predictor.predict_all(
          mshape::pipeline::make_synthetic_proxies(set, variant, 0, set.num_images(), po));
      report(variant == 0 ? "synthetic set, clean" : "synthetic set, corrupted", d.shape_mean,
             d.shape_var, 4);
    }
  }
}
