// The demo on CUDA ([cuda], skipped loudly without a GPU): the session accepts
// runtime.device=cuda and gives the CPU session's predictions.

#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <filesystem>
#include <string>

#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "common/cuda.h"
#include "common/test_support.h"
#include "demo/samples.h"
#include "demo/session.h"
#include "io/config.h"
#include "io/json_file.h"

namespace fs = std::filesystem;

TEST_CASE("demo session accepts runtime.device=cuda and matches the CPU session", "[demo][cuda]") {
  MSHAPE_REQUIRE_CUDA();
  mshape::test::TempDir dir("mshape_cuda_session");
  const std::string body_path = dir.sub("open.npz");
  mshape::body::save_open_body_model(body_path, mshape::body::build_open_body_model());
  mshape::body::BodyModel body(mshape::body::load_body_model(body_path, 10),
                               mshape::body::BodyModelOptions());
  mshape::demo::write_sample_group(dir.sub("group"), mshape::demo::render_sample_group(*body));
  const std::string ckpt =
      (fs::path(MSHAPE_SOURCE_DIR) / mshape::demo::kDefaultCheckpoint).string();
  auto run = [&](const std::string& device) {
    mshape::demo::DemoConfig cfg;
    mshape::io::load_config(
        cfg, "",
        {"checkpoint=" + ckpt, "body_model=" + body_path, "runtime.device=" + device,
         "runtime.threads=2", "demo.uncertainty_samples=4", "demo.view_size=128",
         "front_end.type=files",
         "front_end.files.keypoints=" + dir.sub("group/annotations/keypoints.json"),
         "front_end.files.masks=" + dir.sub("group/masks")});
    mshape::demo::DemoSession session(cfg);
    const auto res = session.run({dir.sub("group")}, dir.sub("out_" + device));
    CHECK(res.usable == 4);
    return mshape::io::load_json_file(dir.sub("out_" + device + "/results.json"));
  };
  const auto cpu = run("cpu"), gpu = run("cuda");
  REQUIRE(cpu.at("images").size() == gpu.at("images").size());
  for (size_t i = 0; i < cpu.at("images").size(); ++i) {
    const auto& a = cpu.at("images").at(i).at("shape_mean");
    const auto& b = gpu.at("images").at(i).at("shape_mean");
    REQUIRE(a.size() == b.size());
    for (size_t k = 0; k < a.size(); ++k)
      CHECK(b.at(k).get<double>() == Approx(a.at(k).get<double>()).margin(2e-3));
  }
}
