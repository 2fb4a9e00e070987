#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <unistd.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "body/model_data.h"
#include "core/error.h"
#include "core/fs.h"
#include "io/config.h"
#include "model/head.h"
#include "pipeline/trainer.h"
#include "testing/figure_model.h"
#include "csv_reader.h"
#include "trainer_fixtures.h"

namespace fs = std::filesystem;
namespace p = mshape::pipeline;

using mshape::test::csv_rows;
using mshape::test::temp_dir;
using mshape::test::tiny;

namespace {
std::vector<torch::Tensor> checkpoint_params(const std::string& path) {
  return mshape::test::checkpoint_params(path, tiny(1).network);
}
size_t model_params_count(const mshape::model::NetworkOptions& network) {
  return mshape::model::DistributionNetwork(network)->parameters().size();
}
}  // namespace

TEST_CASE("training writes its outputs and resumes bit for bit", "[pipeline][trainer]") {
  const auto straight = temp_dir("straight"), split = temp_dir("split");
  auto r = p::train(tiny(4), straight, false);
  CHECK(r.last_step == 4);
  for (auto f : {"config.yaml", "log.txt", "metrics.csv", "val.csv", "loss.png", "val.png",
                 "checkpoints/latest", "checkpoints/step_00000004.pt"}) {
    CHECK(fs::exists(fs::path(straight) / f));
  }
  CHECK(mshape::read_text_file(straight + "/checkpoints/latest") == "step_00000004.pt\n");
  CHECK(r.final_pve_t_sc_mm > 0);
  // val.csv: kValCsvHeader, every column in every row; clean and corrupted sets.
  {
    std::ifstream in(straight + "/val.csv");
    std::string line;
    std::getline(in, line);
    CHECK(line == p::kValCsvHeader);
    const auto columns = std::count(line.begin(), line.end(), ',');
    int rows = 0;
    while (std::getline(in, line)) {
      CHECK(std::count(line.begin(), line.end(), ',') == columns);
      ++rows;
    }
    CHECK(rows == 2);
  }
  for (const p::ValidationFigures* f : {&r.final_corrupted, &r.final_clean}) {
    CHECK(f->pve_t_sc_mm > 0);
    CHECK(f->mpjpe_sc_mm > 0);
    CHECK(f->pa_mpjpe_mm > 0);
    CHECK(f->pa_mpjpe_mm <= f->mpjpe_sc_mm + 1e-6);  // a rotation can only help
    CHECK(f->orient_median_deg >= 0);
    CHECK(f->orient_median_deg <= 180);
    CHECK(f->orient_mean_deg >= 0);
    CHECK(f->orient_mean_deg <= 180);
  }
  CHECK(r.final_corrupted.pve_t_sc_mm == r.final_pve_t_sc_mm);
  // One seed scheme: the clean set holds the same bodies (same mean-shape baseline).
  CHECK(r.final_clean.mean_shape_pve_t_sc_mm == r.final_corrupted.mean_shape_pve_t_sc_mm);

  p::train(tiny(2), split, false);
  auto r2 = p::train(tiny(4), split, true);
  CHECK(r2.last_step == 4);
  CHECK(csv_rows(split + "/metrics.csv") == csv_rows(straight + "/metrics.csv"));
  CHECK(csv_rows(split + "/val.csv") == csv_rows(straight + "/val.csv"));
  auto a = checkpoint_params(straight + "/checkpoints/step_00000004.pt");
  auto b = checkpoint_params(split + "/checkpoints/step_00000004.pt");
  REQUIRE(a.size() == b.size());
  REQUIRE(!a.empty());
  for (size_t i = 0; i < a.size(); ++i) CHECK(torch::equal(a[i], b[i]));

  // A finished run resumed again (e.g. to redraw its plots): no step to take,
  // and no second validation row for its last step (3 is not a val_every step,
  // so its row came from the final validation).
  const auto odd = temp_dir("odd");
  p::train(tiny(3), odd, false);
  const auto rows3 = csv_rows(odd + "/val.csv");
  CHECK(rows3.size() == 2);  // steps 2 and 3
  CHECK(p::train(tiny(3), odd, true).last_step == 3);
  CHECK(csv_rows(odd + "/val.csv") == rows3);
}

TEST_CASE("resume keeps the rows of a val.csv from before the pose columns",
          "[pipeline][trainer]") {
  const auto dir = temp_dir("old_val");
  p::train(tiny(2), dir, false);
  // As an older build wrote it: step, PVE-T-SC, MPJPE-SC, mean-shape baseline.
  mshape::write_file_atomic(
      dir + "/val.csv", "step,pve_t_sc_mm,mpjpe_sc_mm,mean_shape_pve_t_sc_mm\n2,12.5,150,15.4\n");
  CHECK(p::train(tiny(4), dir, true).last_step == 4);
  std::ifstream in(dir + "/val.csv");
  std::string header, old_row, new_row;
  std::getline(in, header);
  std::getline(in, old_row);
  std::getline(in, new_row);
  CHECK(header == p::kValCsvHeader);
  CHECK(old_row == "2,12.5,150,15.4");
  CHECK(new_row.rfind("4,", 0) == 0);
  CHECK(std::count(new_row.begin(), new_row.end(), ',') ==
        std::count(header.begin(), header.end(), ','));
  CHECK(fs::exists(dir + "/val.png"));
}

TEST_CASE("metrics.csv logs the 3D joint term (loss.lambda_joints3d)", "[pipeline][trainer]") {
  // metrics.csv's j3d column (after vert, before lr): 0 when the term is off,
  // its value in mm when on.
  const auto j3d_column = [](const std::string& dir) {
    const auto rows = mshape::pipeline::test::read_csv(dir + "/metrics.csv");
    const size_t col = mshape::pipeline::test::csv_column(rows, "j3d");
    CHECK(col == mshape::pipeline::test::csv_column(rows, "vert") + 1);
    std::vector<double> out;
    for (size_t r = 1; r < rows.size(); ++r) out.push_back(std::stod(rows[r].at(col)));
    return out;
  };
  const auto off = temp_dir("j3d_off"), on = temp_dir("j3d_on");
  auto o = tiny(2);
  o.log_every = 1;
  p::train(o, off, false);
  o.loss.lambda_joints3d = 1.0;
  p::train(o, on, false);
  const auto a = j3d_column(off), b = j3d_column(on);
  REQUIRE(a.size() == 2);
  REQUIRE(b.size() == 2);
  for (double v : a) CHECK(v == 0.0);
  for (double v : b) CHECK(v > 1.0);  // mm: an untrained network is centimetres off
}

TEST_CASE("resume refuses a changed config", "[pipeline][trainer]") {
  const auto dir = temp_dir("changed");
  p::train(tiny(2), dir, false);
  const std::string config_before = mshape::read_text_file(dir + "/config.yaml");
  auto o = tiny(4);
  o.optim.lr = 1e-3;
  CHECK_THROWS_WITH(p::train(o, dir, true), Catch::Contains("different config"));
  // The refused config did not replace the run's own.
  CHECK(mshape::read_text_file(dir + "/config.yaml") == config_before);
  CHECK_THROWS_WITH(p::train(tiny(4), temp_dir("empty"), true),
                    Catch::Contains("nothing to resume"));
}

TEST_CASE("a diverging run stops with a clear message and keeps the last good checkpoint",
          "[pipeline][trainer]") {
  const auto dir = temp_dir("nan");
  auto o = tiny(50);
  o.optim.lr = 1e30;  // the first update blows the weights up
  o.checkpoint_every = 1;
  CHECK_THROWS_WITH(p::train(o, dir, false), Catch::Contains("loss is not finite"));
  const auto latest = mshape::read_text_file(dir + "/checkpoints/latest");
  const auto ckpt = dir + "/checkpoints/" + latest.substr(0, latest.size() - 1);
  CHECK(fs::exists(ckpt));
  for (const auto& t : checkpoint_params(ckpt)) CHECK(torch::isfinite(t).all().item<bool>());
}

TEST_CASE("a stop request (SIGINT) saves a checkpoint and returns", "[pipeline][trainer]") {
  const auto dir = temp_dir("stop");
  auto o = tiny(1000000);
  o.val_every = 0;
  o.val_samples = 2;
  std::thread stopper([&] {
    // Ask to stop once the first checkpoint is there, as a user pressing ^C.
    while (!fs::exists(dir + "/checkpoints/latest"))
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    p::request_stop();
  });
  auto r = p::train(o, dir, false);
  stopper.join();
  CHECK(r.interrupted);
  CHECK(r.last_step < 1000000);
  char name[64];
  std::snprintf(name, sizeof name, "step_%08lld.pt\n", static_cast<long long>(r.last_step));
  CHECK(mshape::read_text_file(dir + "/checkpoints/latest") == name);
}

TEST_CASE("bad training options are rejected", "[pipeline][trainer]") {
  auto o = tiny(2);
  o.batch_size = 0;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("batch_size"));
  o = tiny(2);
  o.body_model = "/nonexistent/model.npz";
  CHECK_THROWS_WITH(p::train(o, temp_dir("missing"), false),
                    Catch::Contains("/nonexistent/model.npz"));
}

TEST_CASE("learning-rate schedules: constant, cosine to final_lr_factor, warm-up",
          "[pipeline][trainer]") {
  p::OptimOptions o;
  o.lr = 1e-3;
  CHECK(o.lr_at(0, 100) == 1e-3);
  CHECK(o.lr_at(99, 100) == 1e-3);
  o.schedule = p::LrSchedule::kCosine;
  o.final_lr_factor = 0.1;
  CHECK(o.lr_at(0, 100) == Approx(1e-3));
  CHECK(o.lr_at(50, 100) == Approx(0.55e-3));
  CHECK(o.lr_at(100, 100) == Approx(1e-4));
  CHECK(o.lr_at(75, 100) < o.lr_at(74, 100));
  o.warmup_steps = 10;
  CHECK(o.lr_at(0, 100) == Approx(1e-4));  // 1/10 of the cosine's start
  CHECK(o.lr_at(4, 100) < o.lr_at(9, 100));
  CHECK_THROWS_WITH(mshape::parse_enum<p::LrSchedule>("linear", "optim.schedule"),
                    "optim.schedule: expected one of constant, cosine; got 'linear'");
  o.final_lr_factor = 2;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("final_lr_factor"));
}

TEST_CASE("init_weights: a run starts from another run's weights, at another resolution too",
          "[pipeline][trainer]") {
  const auto src = temp_dir("init_src"), dst = temp_dir("init_dst");
  p::train(tiny(2), src, false);
  auto o = tiny(2);
  o.synth.encoding.resolution = 48;  // the encoder ends in global pooling
  o.init_weights = src;     // a run folder: its latest checkpoint
  o.optim.lr = 1e-12;       // the weights barely move in one step
  o.steps = 1;
  o.checkpoint_every = 1;
  p::train(o, dst, false);
  const auto a = checkpoint_params(src + "/checkpoints/step_00000002.pt");
  const auto b = checkpoint_params(dst + "/checkpoints/step_00000001.pt");
  REQUIRE(a.size() == b.size());
  const size_t num_params = model_params_count(tiny(1).network);
  for (size_t i = 0; i < num_params; ++i) CHECK(torch::allclose(a[i], b[i], 0, 1e-6));
  // A different architecture is named tensor by tensor.
  auto w = tiny(1);
  w.network.encoder.width = 16;
  w.init_weights = src;
  CHECK_THROWS_WITH(p::train(w, temp_dir("init_bad"), false),
                    Catch::Contains("init_weights tensor") && Catch::Contains("network options"));
  w = tiny(1);
  w.init_weights = "/nonexistent/run";
  CHECK_THROWS_WITH(p::train(w, temp_dir("init_missing"), false),
                    Catch::Contains("/nonexistent/run"));
}

TEST_CASE("committed configs load and configs/smoke.yaml trains then resumes with validation",
          "[pipeline][trainer]") {
  const std::string root = MSHAPE_SOURCE_DIR;
  int n = 0;
  for (const auto& e : fs::directory_iterator(root + "/configs")) {
    if (e.path().extension() != ".yaml") continue;
    INFO(e.path().string());
    p::TrainOptions o;
    CHECK_NOTHROW(mshape::io::load_config(o, e.path().string()));
    CHECK_NOTHROW(o.check());
    ++n;
  }
  CHECK(n >= 3);

  // The CI end-to-end run on the open body model that scripts/setup.sh builds.
  const std::string body = root + "/data/body_models/open_body_neutral.npz";
  INFO("missing " << body << ": run scripts/setup.sh (build_body_model) first");
  REQUIRE(fs::exists(body));
  p::TrainOptions o;
  mshape::io::load_config(o, root + "/configs/smoke.yaml", {"body_model=" + body});
  const auto dir = temp_dir("smoke");
  const auto first = p::train(o, dir, false);
  CHECK(first.last_step == o.steps);
  CHECK(first.final_pve_t_sc_mm > 0);  // validation ran
  CHECK(first.mean_shape_pve_t_sc_mm > 0);
  // Resumed as `train --resume --out DIR --set steps=N` does: from the run's own config.yaml.
  const int64_t total = o.steps + 3;
  p::TrainOptions resumed;
  mshape::io::load_config(resumed, dir + "/config.yaml", {"steps=" + std::to_string(total)});
  CHECK(p::train(resumed, dir, true).last_step == total);
  CHECK(csv_rows(dir + "/metrics.csv").size() == size_t(total));
  const auto val = csv_rows(dir + "/val.csv");
  CHECK(val.size() == size_t(total / o.val_every));
  char latest[32];
  std::snprintf(latest, sizeof latest, "step_%08lld.pt\n", static_cast<long long>(total));
  CHECK(mshape::read_text_file(dir + "/checkpoints/latest") == latest);
}
