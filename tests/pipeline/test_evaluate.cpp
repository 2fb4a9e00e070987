#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "bodybuild/open_model.h"
#include "common/detector_models.h"
#include "common/test_support.h"
#include "core/error.h"
#include "core/fs.h"
#include "csv_reader.h"
#include "data/ssp3d.h"
#include "eval_fixtures.h"
#include "io/json_file.h"
#include "pipeline/evaluate.h"
#include "pipeline/model_file.h"
#include "pipeline/trainer.h"
#include "testing/fixtures.h"

namespace fs = std::filesystem;
namespace p = mshape::pipeline;
namespace t = mshape::pipeline::test;
using Catch::Contains;

namespace {

p::EvalOptions base_options(const std::string& dataset, const std::string& root) {
  p::EvalOptions o =
      t::small_eval_options(mshape::parse_enum<p::EvalDataset>(dataset, "dataset"), root);
  o.checkpoint = t::model_file();
  return o;
}

const std::string& ssp3d_root() {
  static const std::string root = [] {
    auto body = t::load_body();
    mshape::data::Ssp3dFixtureOptions fo;
    fo.images_per_subject = {3, 6};
    fo.seed = 4;
    const std::string r = t::shared_dir().sub("ssp3d");
    mshape::data::write_ssp3d_fixture(r, body, fo);
    return r;
  }();
  return root;
}

const mshape::data::Pw3dFixture& pw3d_fixture() {
  static const mshape::data::Pw3dFixture fx = [] {
    auto body = t::load_body();
    mshape::data::Pw3dFixtureOptions fo;
    fo.num_samples = 5;
    fo.seed = 2;
    return mshape::data::write_pw3d_fixture(t::shared_dir().sub("pw3d"), body, fo);
  }();
  return fx;
}

using mshape::test::error_of;

void check_outputs(const std::string& out, bool groups, bool reliability) {
  for (const char* f : {"results.md", "results.json", "per_sample.csv", "sorted_errors.png",
                        "config.yaml", "log.txt"})
    CHECK(fs::exists(out + "/" + f));
  CHECK(fs::exists(out + "/groups.csv") == groups);
  CHECK(fs::exists(out + "/reliability.png") == reliability);
}

int count_lines(const std::string& path) {
  std::ifstream in(path);
  int n = 0;
  std::string line;
  while (std::getline(in, line)) ++n;
  return n;
}

#ifdef MSHAPE_EVAL_BIN
// Runs a binary; returns its exit status and output (stdout + stderr).
int run(const std::string& cmd, std::string* output) {
  const std::string full = cmd + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  REQUIRE(pipe != nullptr);
  char buf[4096];
  output->clear();
  while (size_t n = std::fread(buf, 1, sizeof buf, pipe)) output->append(buf, n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
std::string common_args() {
  return " --checkpoint " + t::model_file() + " --set body_model=" + t::body_file() +
         " --set runtime.threads=1 --set runtime.device=cpu --set runtime.log_level=warn" +
         " --set allow_body_model_mismatch=true --set proxies=dataset";
}
#endif

// per_sample.csv says what refinement did to each image: its status, the
// joint RMSE before and after and the evidence's temperature (1: one
// untempered fit); its refined rows are results.json's `refined_in_json`.
void check_refine_columns(const std::string& csv, int64_t refined_in_json) {
  const auto rows = t::read_csv(csv);
  const size_t status_col = t::csv_column(rows, "refine_status");
  t::csv_column(rows, "joint_rmse_before");  // REQUIREs the columns
  t::csv_column(rows, "joint_rmse_after");
  const size_t temp_col = t::csv_column(rows, "refine_temperature");
  int64_t refined_rows = 0;
  for (size_t r = 1; r < rows.size(); ++r) {
    CHECK(std::stod(rows[r].at(temp_col)) >= 1.0);
    refined_rows += rows[r].at(status_col) == "refined";
  }
  CHECK(refined_rows == refined_in_json);
  CHECK(refined_rows > 0);
  CHECK(t::csv_mean(csv, "joint_rmse_after") < t::csv_mean(csv, "joint_rmse_before"));
}

}  // namespace

TEST_CASE("eval synthetic: Table 1 and calibration on a generated tiny set",
          "[pipeline][evaluate]") {
  t::TempDir dir;
  const auto o = base_options("synthetic", dir.sub("set"));
  const auto r = p::run_evaluation(o, dir.sub("out"));
  CHECK(fs::exists(dir.sub("set/meta.json")));  // generated on first use
  check_outputs(dir.sub("out"), true, true);
  const auto& table = r.results.at("table1_pve_t_sc_mm");
  REQUIRE(table.size() == 11);
  // Every row is the mean of its groups in groups.csv (3 decimals there).
  for (size_t i = 0; i < table.size(); ++i) {
    const std::string key = table.at(i).at("key").get<std::string>();
    const auto slash = key.find('/');
    for (const char* variant : {"clean", "corrupted"}) {
      INFO(key << " " << variant);
      const double from_csv =
          t::csv_mean(dir.sub("out/groups.csv"), "pve_t_sc_mm",
                      {{"variant", variant},
                       {"groups", key.substr(0, slash)},
                       {"method", key.substr(slash + 1)}});
      CHECK(table.at(i).at(variant).get<double>() == Approx(from_csv).margin(1e-3));
    }
  }
  // Beyond the paper: PC with the training prior divided out, per group kind.
  CHECK(table.at(7).at("key").get<std::string>() == "quadruplets/pc_prior");
  CHECK(table.at(7).at("num_groups").get<int64_t>() == 3);
  CHECK(table.at(7).at("paper_clean").is_null());
  CHECK(table.at(8).at("num_groups").get<int64_t>() == 6);
  // The last row, for scale: always the mean shape (β = 0), the same for any input.
  const auto& base = table.at(10);
  CHECK(base.at("key").get<std::string>() == "mean_shape/-");
  CHECK(base.at("clean").get<double>() == base.at("corrupted").get<double>());
  CHECK(base.at("paper_clean").is_null());
  CHECK(base.at("num_groups").get<int64_t>() == 3);
  CHECK_THAT(r.markdown, Contains("| Always the mean shape (β = 0) |"));
  // Pose of single images, clean then corrupted.
  const auto& pose = r.results.at("pose_single");
  REQUIRE(pose.size() == 2);
  for (size_t i = 0; i < pose.size(); ++i) {
    const auto& pi = pose.at(i);
    CHECK(pi.at("variant").get<std::string>() == (i == 0 ? "clean" : "corrupted"));
    CHECK(pi.at("num_images").get<int64_t>() == 12);
    // The means of the per-image figures in per_sample.csv.
    for (const char* k : {"mpjpe_sc_mm", "pa_mpjpe_mm"})
      CHECK(pi.at(k).get<double>() ==
            Approx(t::csv_mean(dir.sub("out/per_sample.csv"), k,
                               {{"variant", pi.at("variant").get<std::string>()}}))
                .margin(1e-3));
    CHECK(pi.at("pa_mpjpe_mm").get<double>() <= pi.at("mpjpe_sc_mm").get<double>() + 1e-6);
    for (const char* k : {"orient_median_deg", "orient_mean_deg"}) {
      CHECK(pi.at(k).get<double>() >= 0);
      CHECK(pi.at(k).get<double>() <= 180);
    }
  }
  CHECK_THAT(r.markdown, Contains("## Pose, single images"));
  {
    std::ifstream in(dir.sub("out/per_sample.csv"));
    std::string header;
    std::getline(in, header);
    CHECK_THAT(header, Contains(",mpjpe_sc_mm,pa_mpjpe_mm,orient_err_deg"));
  }
  CHECK(table.at(0).at("paper_clean").get<double>() == 14.4);
  CHECK(table.at(2).at("paper_corrupted").get<double>() == 12.8);
  CHECK(table.at(0).at("num_groups").get<int64_t>() == 12);
  CHECK(table.at(1).at("num_groups").get<int64_t>() == 3);
  CHECK(table.at(3).at("num_groups").get<int64_t>() == 6);
  const auto& cal = r.results.at("calibration");
  // Per variant: β, θ, θ on the dims the set varies, θ on its near-constant
  // dims (the original sampler holds some nearly fixed), β PC quadruplets, and
  // the same with the training prior divided out.
  REQUIRE(cal.size() == 12);
  for (size_t i = 0; i < cal.size(); ++i) {
    const double c1 = cal.at(i).at("within_1sigma").get<double>();
    const double c2 = cal.at(i).at("within_2sigma").get<double>();
    CHECK(c1 >= 0);
    CHECK(c1 <= c2);
    CHECK(c2 <= 1);
  }
  for (size_t v = 0; v < 2; ++v) {
    const auto& whole = cal.at(6 * v + 1);
    const auto& varied = cal.at(6 * v + 2);
    const auto& fixed = cal.at(6 * v + 3);
    CHECK(cal.at(6 * v + 5).at("group").get<std::string>() == "shape_pc_prior_quadruplets");
    CHECK(whole.at("group").get<std::string>() == "pose");
    CHECK(varied.at("group").get<std::string>() == "pose_varied");
    CHECK(fixed.at("group").get<std::string>() == "pose_near_constant");
    const auto n = whole.at("num_values").get<int64_t>();
    const auto nv = varied.at("num_values").get<int64_t>();
    const auto nf = fixed.at("num_values").get<int64_t>();
    CHECK(n == 12 * 69);
    CHECK(nv + nf == n);
    CHECK(nv % 12 == 0);  // whole dimensions, every image
    // The parts are a partition: their coverages average to the whole's.
    for (const char* k : {"within_1sigma", "within_2sigma"})
      CHECK((nv * varied.at(k).get<double>() + nf * fixed.at(k).get<double>()) / double(n) ==
            Approx(whole.at(k).get<double>()).margin(1e-12));
  }
  CHECK_THAT(r.markdown, Contains("dims with set spread ≥ 0.06 rad"));
  // Per-β components: every component for both variants, in order.
  const auto& comp = r.results.at("shape_components");
  REQUIRE(comp.size() == 20);
  for (size_t i = 0; i < comp.size(); ++i) {
    const auto& ci = comp.at(i);
    CHECK(ci.at("variant").get<std::string>() == (i < 10 ? "clean" : "corrupted"));
    CHECK(ci.at("component").get<int64_t>() == int64_t(i % 10 + 1));
    CHECK(ci.at("true_std").get<double>() > 0);
    CHECK(ci.at("rmse_single").get<double>() >= 0);
    CHECK(ci.at("mean_sigma_single").get<double>() > 0);
    CHECK(ci.at("r2_single").get<double>() <= 1);
    CHECK(ci.at("r2_pc_quadruplets").get<double>() <= 1);
  }
  CHECK_THAT(r.markdown, Contains("## Shape components"));
  CHECK(count_lines(dir.sub("out/per_sample.csv")) == 1 + 2 * 12);
  CHECK_THAT(r.markdown, Contains("| Single-Input | Ours |"));
  // results.json on disk is what was returned.
  CHECK(mshape::io::load_json_file(dir.sub("out/results.json")).at("table1_pve_t_sc_mm") == table);

  // Reusing the set: same figures (the set and the model are deterministic).
  const auto r2 = p::run_evaluation(o, dir.sub("out2"));
  CHECK(r2.results.at("table1_pve_t_sc_mm") == table);

  // calibration_varied_std 0: no split, the three rows per variant as before.
  auto o0 = o;
  o0.calibration_varied_std = 0;
  CHECK(p::run_evaluation(o0, dir.sub("out0")).results.at("calibration").size() == 8);
  o0.calibration_varied_std = -1;
  CHECK_THROWS_WITH(p::run_evaluation(o0, dir.sub("outbad")),
                    Contains("calibration_varied_std must be finite and >= 0"));

  // One body has no spread of β: R² is null (– in the markdown), not inf or NaN.
  auto o1 = o;
  o1.max_samples = 1;
  const auto r1 = p::run_evaluation(o1, dir.sub("out1"));
  CHECK(r1.results.at("shape_components").at(0).at("r2_single").is_null());
  CHECK(r1.results.at("shape_components").at(0).at("rmse_single").get<double>() >= 0);
  CHECK_THAT(r1.markdown, Contains("| clean | 1 | 0.00 |"));
}

TEST_CASE("eval synthetic with refinement: through each image's own camera, or weak perspective",
          "[pipeline][evaluate]") {
  t::TempDir dir;
  auto o = base_options("synthetic", dir.sub("set"));
  o.refine = true;
  const auto known = p::run_evaluation(o, dir.sub("known"));
  // A wrong focal length, as a photo's guess would be: the true one × 2.
  o.refine_focal_scale = 2;
  const auto longer = p::run_evaluation(o, dir.sub("focal2"));
  CHECK(longer.results.at("refinement").at("focal_scale").get<double>() == 2);
  CHECK(known.results.at("refinement").at("focal_scale").get<double>() == 1);
  CHECK_THAT(longer.markdown, Contains("with its focal length × 2"));
  CHECK(longer.results.at("pose_single").at(0).at("mpjpe_sc_mm").get<double>() !=
        known.results.at("pose_single").at(0).at("mpjpe_sc_mm").get<double>());
  o.refine_focal_scale = 0;
  CHECK_THROWS_WITH(o.check(), Contains("refine_focal_scale must be > 0"));
  o.refine_focal_scale = 1;
  o.refine_known_camera = false;
  const auto weak = p::run_evaluation(o, dir.sub("weak"));
  CHECK(!weak.results.at("refinement").contains("focal_scale"));
  CHECK(known.results.at("refinement").at("camera").get<std::string>() == "known");
  CHECK(weak.results.at("refinement").at("camera").get<std::string>() == "weak_perspective");
  CHECK_THAT(known.markdown, Contains("through each image's true camera"));
  CHECK_THAT(weak.markdown, Contains("through the weak-perspective camera"));
  // The same predictions, refined through other cameras: other poses.
  const auto& pk = known.results.at("pose_single").at(0), &pw = weak.results.at("pose_single").at(0);
  CHECK(pk.at("mpjpe_sc_mm").get<double>() != pw.at("mpjpe_sc_mm").get<double>());
  // per_sample.csv's refinement columns, the counts matching results.json's.
  int64_t refined_json = 0;
  for (const char* v : {"clean", "corrupted"}) {
    const auto& counts = known.results.at("refinement").at(v).at("status_counts");
    if (counts.contains("refined")) refined_json += counts.at("refined").get<int64_t>();
  }
  check_refine_columns(dir.sub("known/per_sample.csv"), refined_json);
}

TEST_CASE("eval's refinement defaults are the synthetic set's, the demo's are RefineOptions'",
          "[pipeline][evaluate]") {
  // docs/refinement.md "Noisy evidence": the network's own β prior and the
  // tempered second fit on rendered proxies; photos keep the untempered fit.
  const p::EvalOptions eval_options;
  CHECK(eval_options.refinement.shape_prior_weight == 1.0);
  CHECK(eval_options.refinement.noise_reference == 0.007);
  CHECK_NOTHROW(eval_options.refinement.check());
  const mshape::refine::RefineOptions photo;
  CHECK(photo.noise_reference == 0);
  CHECK(photo.shape_prior_weight == 10.0);
}

TEST_CASE("eval ssp3d: groups of N = 1..5, PC and Mean, on the rendered fixture",
          "[pipeline][evaluate]") {
  t::TempDir dir;
  const auto o = base_options("ssp3d", ssp3d_root());
  const auto r = p::run_evaluation(o, dir.sub("out"));
  check_outputs(dir.sub("out"), true, false);
  const auto& table = r.results.at("table2_pve_t_sc_mm");
  REQUIRE(table.size() == 9);  // N = 1 (single) + N = 2..5 x {Mean, PC}
  const double single = r.results.at("single_pve_t_sc_mm").get<double>();
  CHECK(table.at(0).at("max_group_size").get<int64_t>() == 1);
  CHECK(table.at(0).at("pve_t_sc_mm").get<double>() == Approx(single).epsilon(1e-9));
  CHECK(table.at(0).at("paper").get<double>() == 15.2);
  CHECK(r.results.at("num_subjects").get<int64_t>() == 2);
  // The single-image figures and the N = 5 rows are the means of per_sample.csv's columns.
  const std::string csv = dir.sub("out/per_sample.csv");
  CHECK(single == Approx(t::csv_mean(csv, "pve_t_sc_single_mm")).margin(1e-3));
  CHECK(r.results.at("single_pve_pa_mm").get<double>() ==
        Approx(t::csv_mean(csv, "pve_pa_single_mm")).margin(1e-3));
  CHECK(table.at(7).at("max_group_size").get<int64_t>() == 5);
  CHECK(table.at(7).at("method").get<std::string>() == "mean");
  CHECK(table.at(7).at("pve_t_sc_mm").get<double>() ==
        Approx(t::csv_mean(csv, "pve_t_sc_mean_n5_mm")).margin(1e-3));
  CHECK(table.at(8).at("pve_t_sc_mm").get<double>() ==
        Approx(t::csv_mean(csv, "pve_t_sc_pc_n5_mm")).margin(1e-3));
  CHECK(count_lines(dir.sub("out/per_sample.csv")) == 1 + 9);

  // Gendered ground truth with the neutral file for both genders: same figures.
  auto og = o;
  og.gender = p::GroundTruthGender::kGendered;
  og.body_model_male = og.body_model_female = t::body_file();
  const auto rg = p::run_evaluation(og, dir.sub("out_gendered"));
  CHECK(rg.results.at("model").at("ground_truth").get<std::string>() == "gendered");
  CHECK(r.results.at("model").at("ground_truth").get<std::string>() == "neutral");
  CHECK_THAT(rg.markdown, Contains("ground truth: gendered ("));
  CHECK(r.results.at("protocol").at("proxies").get<std::string>() == "dataset");
  auto oa = og;  // gender = auto: gendered because both files are given
  oa.gender = p::GroundTruthGender::kAuto;
  CHECK(p::run_evaluation(oa, dir.sub("out_auto"))
            .results.at("model")
            .at("ground_truth")
            .get<std::string>() == "gendered");
  const auto& tg = rg.results.at("table2_pve_t_sc_mm");
  REQUIRE(tg.size() == table.size());
  for (size_t i = 0; i < tg.size(); ++i)
    CHECK(tg.at(i).at("pve_t_sc_mm").get<double>() ==
          Approx(table.at(i).at("pve_t_sc_mm").get<double>()).epsilon(1e-5));
  og.body_model_female.clear();
  CHECK_THAT(error_of([&] { p::run_evaluation(og, dir.sub("x")); }),
             Contains("gender=gendered needs body_model_male and body_model_female"));

  // Several shuffles: N = 1 does not depend on the shuffle.
  auto os = o;
  os.ssp3d.num_shuffles = 3;
  const auto rs = p::run_evaluation(os, dir.sub("out_shuffles"));
  CHECK(rs.results.at("table2_pve_t_sc_mm").at(0).at("pve_t_sc_mm").get<double>() ==
        Approx(single).epsilon(1e-9));
}

TEST_CASE("eval 3dpw: 14-joint MPJPE-SC and MPJPE-PA on the rendered fixture",
          "[pipeline][evaluate]") {
  t::TempDir dir;
  const auto& fx = pw3d_fixture();
  auto o = base_options("3dpw", fx.root);
  o.pw3d.regressor = fx.regressor_path;
  const auto r = p::run_evaluation(o, dir.sub("out"));
  check_outputs(dir.sub("out"), false, false);
  const auto& t5 = r.results.at("table5");
  const double sc = t5.at("mpjpe_sc_mm").get<double>(), pa = t5.at("mpjpe_pa_mm").get<double>();
  // The means of the per-sample errors; Procrustes never does worse than scale alone.
  CHECK(sc == Approx(t::csv_mean(dir.sub("out/per_sample.csv"), "mpjpe_sc_mm")).margin(1e-3));
  CHECK(pa == Approx(t::csv_mean(dir.sub("out/per_sample.csv"), "mpjpe_pa_mm")).margin(1e-3));
  CHECK(pa <= sc + 1e-6);
  CHECK(t5.at("paper_predicted_inputs").at("mpjpe_sc_mm").get<double>() == 90.9);
  CHECK(r.results.at("num_samples").get<int64_t>() == 5);
  CHECK(count_lines(dir.sub("out/per_sample.csv")) == 1 + 5);

  o.pw3d.regressor = dir.sub("J_regressor_h36m.npy");
  const auto err = error_of([&] { p::run_evaluation(o, dir.sub("x")); });
  CHECK_THAT(err, Contains("J_regressor_h36m.npy: H36M joint regressor not found"));
  CHECK_THAT(err, Contains("SPIN"));
}

TEST_CASE("eval ssp3d and 3dpw with refinement: each image refined against its proxy",
          "[pipeline][evaluate]") {
  t::TempDir dir;
  // What refinement did, per image and in results.json, the same counts.
  const auto check_refined = [](const nlohmann::json& results, const std::string& csv,
                                int64_t n) {
    const auto& ref = results.at("refinement");
    CHECK(ref.at("camera").get<std::string>() == "weak_perspective");
    int64_t total = 0, refined = 0;
    for (const auto& [k, v] : ref.at("status_counts").items()) {
      total += v.get<int64_t>();
      if (k == "refined") refined = v.get<int64_t>();
    }
    CHECK(total == n);
    check_refine_columns(csv, refined);
  };

  auto o = base_options("ssp3d", ssp3d_root());
  const auto plain = p::run_evaluation(o, dir.sub("ssp3d"));
  o.refine = true;
  const auto r = p::run_evaluation(o, dir.sub("ssp3d_refined"));
  check_refined(r.results, dir.sub("ssp3d_refined/per_sample.csv"), 9);
  CHECK_THAT(r.markdown, Contains("refined** at test time"));
  CHECK(!plain.results.contains("refinement"));
  CHECK(r.results.at("single_pve_t_sc_mm").get<double>() !=
        plain.results.at("single_pve_t_sc_mm").get<double>());
  CHECK(r.results.at("table2_pve_t_sc_mm").size() == plain.results.at("table2_pve_t_sc_mm").size());

  const auto& fx = pw3d_fixture();
  auto o3 = base_options("3dpw", fx.root);
  o3.pw3d.regressor = fx.regressor_path;
  const auto plain3 = p::run_evaluation(o3, dir.sub("pw3d"));
  o3.refine = true;
  const auto r3 = p::run_evaluation(o3, dir.sub("pw3d_refined"));
  check_refined(r3.results, dir.sub("pw3d_refined/per_sample.csv"), 5);
  CHECK_THAT(r3.markdown, Contains("refined** at test time"));
  CHECK(r3.results.at("table5").at("mpjpe_pa_mm").get<double>() !=
        plain3.results.at("table5").at("mpjpe_pa_mm").get<double>());
}

TEST_CASE("eval: missing model and dataset files are one-line errors", "[pipeline][evaluate]") {
  t::TempDir dir;
  auto o = base_options("ssp3d", dir.sub("no_ssp3d"));
  const auto e1 = error_of([&] { p::run_evaluation(o, dir.sub("out")); });
  CHECK_THAT(e1, Contains("no_ssp3d"));
  CHECK_THAT(e1, Contains("github.com/akashsengupta1997/SSP-3D"));
  CHECK(e1.find('\n') == std::string::npos);
  o.checkpoint = dir.sub("default.pt");
  CHECK_THAT(error_of([&] { p::run_evaluation(o, dir.sub("out")); }),
             Contains("default.pt: model not found"));
  auto o3 = base_options("3dpw", dir.sub("no_3dpw"));
  o3.pw3d.regressor = pw3d_fixture().regressor_path;
  CHECK_THAT(error_of([&] { p::run_evaluation(o3, dir.sub("out")); }),
             Contains("no_3dpw/3dpw_test.npz"));
}

TEST_CASE("eval: a non-SMPL network on SSP-3D / 3DPW labels is refused in one line",
          "[pipeline][evaluate]") {
  t::TempDir dir;
  auto o = base_options("ssp3d", ssp3d_root());
  o.allow_body_model_mismatch = false;
  const auto e = error_of([&] { p::run_evaluation(o, dir.sub("out")); });
  CHECK_THAT(e, Contains(t::body_file() + ": the network's body model has 1500 vertices"));
  CHECK_THAT(e, Contains("6890"));
  CHECK_THAT(e, Contains("allow_body_model_mismatch=true"));
  CHECK(e.find('\n') == std::string::npos);
  auto o3 = base_options("3dpw", pw3d_fixture().root);
  o3.pw3d.regressor = pw3d_fixture().regressor_path;
  o3.allow_body_model_mismatch = false;
  CHECK_THAT(error_of([&] { p::run_evaluation(o3, dir.sub("out3")); }),
             Contains("labels are SMPL parameters"));
  // The synthetic set is made with the network's own body model: no guard.
  auto os = base_options("synthetic", dir.sub("set"));
  os.allow_body_model_mismatch = false;
  CHECK_NOTHROW(p::run_evaluation(os, dir.sub("out_syn")));
}

namespace {
// The open body model (a human shape the detectors recognise), once per process.
const std::string& open_body_file() {
  static const std::string f = [] {
    const std::string path = t::shared_dir().sub("open_body.npz");
    mshape::body::save_open_body_model(path, mshape::body::build_open_body_model());
    return path;
  }();
  return f;
}
mshape::body::BodyModel load_open_body() {
  mshape::body::BodyModelOptions bo;
  bo.model_path = open_body_file();
  return mshape::body::BodyModel(bo);
}
}  // namespace

TEST_CASE("eval ssp3d and 3dpw with detector proxies on rendered fixtures with images",
          "[pipeline][evaluate][detector]") {
  const std::string models = mshape::test::models_dir();
  if (models.empty()) return;
  t::TempDir dir;
  auto body = load_open_body();
  mshape::data::Ssp3dFixtureOptions so;
  so.images_per_subject = {2, 2};
  so.seed = 3;
  mshape::data::write_ssp3d_fixture(dir.sub("ssp3d"), body, so);
  auto o = base_options("ssp3d", dir.sub("ssp3d"));
  o.body_model = open_body_file();
  o.proxies = p::EvalProxies::kDetector;
  o.front_end.embedded.models_dir = models;
  o.ssp3d.group_sizes = {1, 2};
  const auto r = p::run_evaluation(o, dir.sub("out_ssp3d"));
  const auto& prot = r.results.at("protocol");
  CHECK(prot.at("proxies").get<std::string>() == "detector");
  CHECK(prot.at("front_end").get<std::string>().find("embedded") != std::string::npos);
  CHECK(prot.at("detector_failures").size() == 0);  // every rendered person is found
  CHECK(std::isfinite(r.results.at("single_pve_t_sc_mm").get<double>()));
  CHECK_THAT(r.markdown, Contains("**proxies = detector**"));
  // The same fixture with the dataset's own silhouettes and joints.
  auto od = o;
  od.proxies = p::EvalProxies::kDataset;
  const auto rd = p::run_evaluation(od, dir.sub("out_ssp3d_dataset"));
  CHECK(rd.results.at("protocol").at("proxies").get<std::string>() == "dataset");
  CHECK(std::isfinite(rd.results.at("single_pve_t_sc_mm").get<double>()));
  CHECK_THAT(rd.markdown, Contains("**proxies = dataset**"));
  // The files front end (a user's own detector) on the same photos: keypoints
  // and masks in the photo's pixels, so it sees the whole photo.
  {
    const auto ds = mshape::data::load_ssp3d([&] {
      mshape::data::Ssp3dOptions lo;
      lo.root = dir.sub("ssp3d");
      return lo;
    }());
    nlohmann::json images = nlohmann::json::array(), anns = nlohmann::json::array();
    for (int64_t i = 0; i < ds.size(); ++i) {
      nlohmann::json im, a;
      im["id"] = i + 1;
      im["file_name"] = ds.fnames[size_t(i)];
      images.push_back(im);
      nlohmann::json kp = nlohmann::json::array();
      for (int k = 0; k < 17; ++k)
        for (int c = 0; c < 3; ++c) kp.emplace_back(double(ds.joints2d[i][k][c].item<float>()));
      a["image_id"] = i + 1;
      a["keypoints"] = nlohmann::json(std::move(kp));
      anns.push_back(a);
    }
    nlohmann::json root;
    root["images"] = nlohmann::json(std::move(images));
    root["annotations"] = nlohmann::json(std::move(anns));
    mshape::io::save_json_file(dir.sub("ssp3d_keypoints.json"), root);
  }
  auto of = o;
  of.front_end.type = mshape::proxy::FrontEndType::kFiles;
  of.front_end.files.keypoints = dir.sub("ssp3d_keypoints.json");
  of.front_end.files.masks = dir.sub("ssp3d/silhouettes");
  const auto rf = p::run_evaluation(of, dir.sub("out_ssp3d_files"));
  CHECK(rf.results.at("protocol").at("detector_failures").size() == 0);
  CHECK(rf.results.at("protocol").at("front_end").get<std::string>().find("files") !=
        std::string::npos);
  CHECK(std::isfinite(rf.results.at("single_pve_t_sc_mm").get<double>()));

  // 3DPW as SPIN writes it: imgname, center, scale, pose, shape, gender, no joints.
  mshape::data::Pw3dFixtureOptions po;
  po.num_samples = 3;
  po.write_part = false;
  po.seed = 5;
  const auto fx = mshape::data::write_pw3d_fixture(dir.sub("pw3d"), body, po);
  auto o3 = base_options("3dpw", fx.root);
  o3.body_model = open_body_file();
  o3.pw3d.regressor = fx.regressor_path;
  o3.proxies = p::EvalProxies::kDataset;
  CHECK_THAT(error_of([&] { p::run_evaluation(o3, dir.sub("x")); }),
             Contains("use --set proxies=detector"));
  o3.proxies = p::EvalProxies::kDetector;
  o3.front_end.embedded.models_dir = models;
  const auto r3 = p::run_evaluation(o3, dir.sub("out_pw3d"));
  CHECK(r3.results.at("protocol").at("detector_failures").size() == 0);
  CHECK(r3.results.at("num_samples").get<int64_t>() == 3);
  CHECK(std::isfinite(r3.results.at("table5").at("mpjpe_sc_mm").get<double>()));
  CHECK_THAT(r3.markdown, Contains("picked by SPIN's center and scale"));
}

#ifdef MSHAPE_EVAL_BIN
TEST_CASE("the eval and export_model binaries", "[pipeline][evaluate][app]") {
  t::TempDir dir;
  std::string out;
  // synthetic (generated on first use), ssp3d, 3dpw.
  CHECK(run(std::string(MSHAPE_EVAL_BIN) + " --dataset synthetic --data-root " + dir.sub("set") +
                " --out " + dir.sub("o_syn") + common_args() +
                " --set synthetic.num_bodies=2 --set synthetic.synth.resolution=32",
            &out) == 0);
  CHECK_THAT(out, Contains("Single-Input"));
  CHECK(fs::exists(dir.sub("o_syn/results.json")));
  // The set exists now: the same keys score it silently (threads change no
  // image); other synthetic.* keys are not silently ignored.
  const std::string again = std::string(MSHAPE_EVAL_BIN) + " --dataset synthetic --data-root " +
                            dir.sub("set") + " --out " + dir.sub("o_syn2") + common_args() +
                            " --set synthetic.num_bodies=2 --set synthetic.synth.resolution=32";
  CHECK(run(again + " --set synthetic.threads=1", &out) == 0);
  CHECK_THAT(out, !Contains("other synthetic.* options"));
  CHECK(run(again + " --set synthetic.synth.framing.enabled=true", &out) == 0);
  CHECK_THAT(out, Contains("was made with other synthetic.* options than this run's"));
  CHECK(run(std::string(MSHAPE_EVAL_BIN) + " --dataset ssp3d --data-root " + ssp3d_root() +
                " --out " + dir.sub("o_ssp") + common_args(),
            &out) == 0);
  CHECK(fs::exists(dir.sub("o_ssp/results.md")));
  CHECK(run(std::string(MSHAPE_EVAL_BIN) + " --dataset 3dpw --data-root " + pw3d_fixture().root +
                " --out " + dir.sub("o_pw") + common_args() +
                " --set pw3d.regressor=" + pw3d_fixture().regressor_path,
            &out) == 0);
  CHECK(fs::exists(dir.sub("o_pw/sorted_errors.png")));
  // A missing dataset: non-zero exit, one line naming the file.
  CHECK(run(std::string(MSHAPE_EVAL_BIN) + " --dataset ssp3d --data-root " + dir.sub("none") +
                " --out " + dir.sub("o_none") + common_args(),
            &out) != 0);
  CHECK_THAT(out, Contains("none: SSP-3D folder not found; SSP-3D comes from https://"));
  // export_model: a model file from a run folder, fp16, usable by eval.
  p::TrainOptions to;
  to.body_model = t::body_file();
  to.runtime.threads = 1;
  to.runtime.device = "cpu";
  to.network.encoder.width = 8;
  to.synth.encoding.resolution = 32;
  to.batch_size = 2;
  to.steps = 1;
  to.val_every = 0;
  to.val_samples = 2;
  to.loss.num_samples = 2;
  p::train(to, dir.sub("run"), false);
  CHECK(run(std::string(MSHAPE_EXPORT_MODEL_BIN) + " --checkpoint " + dir.sub("run") + " --out " +
                dir.sub("exported.pt") + " --fp16",
            &out) == 0);
  auto m = p::load_model_file(dir.sub("exported.pt"), torch::kCPU);
  CHECK(m.kind == "model_file");
  CHECK(m.info.step == 1);
  // Several inputs: the mean of their weights (pipeline::average_models).
  CHECK(run(std::string(MSHAPE_EXPORT_MODEL_BIN) + " --checkpoint " + dir.sub("run") + " " +
                dir.sub("exported.pt") + " --out " + dir.sub("mean.pt"),
            &out) == 0);
  CHECK_THAT(p::load_model_file(dir.sub("mean.pt"), torch::kCPU).info.source,
             Contains("mean of ") && Contains("exported.pt"));
}
#endif
