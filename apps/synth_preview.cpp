// synth_preview: writes a PNG grid of synthetic training samples (proxy
// channels overlaid, visibility marked) so the generator can be checked by
// eye. Legend in lib/synth/preview.h.
//
//   synth_preview --n 16 --out DIR [--config FILE] [--set synth.KEY=VALUE ...]
//                 [--body-model PATH|figure] [--first I] [--cols C]
//                 [--poses N] [--pose-std N]
//
// --poses N: instead of proxies, DIR/pose_grid.png: N poses of the configured
// pose sampler (synth.pose_sampler) on the mean body, shaded, all from the
// same three-quarter view (γ replaced by a 30° yaw, so that the grid shows
// the body pose θ), plus DIR/pose_grid.txt with each tile's family.
// --pose-std N: DIR/pose_std.csv, the std of each of the 72 pose dimensions
// over N samples of the sampler (docs/synthetic_data.md "Spread floor").
// --config takes a training config (configs/*.yaml): only its body_model and
// synth keys are used, so `--config configs/cpu_masks.yaml` shows what that
// recipe trains on.
#include "core/torch_api.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "render/camera.h"
#include "render/image_io.h"
#include "render/rasterizer.h"
#include "render/shading.h"
#include "synth/pose.h"

#include "core/cli.h"
#include "core/error.h"
#include "core/log.h"
#include "core/options.h"
#include "body/default_model.h"
#include "io/config.h"
#include "pipeline/trainer.h"
#include "io/image.h"
#include "synth/generator.h"
#include "synth/preview.h"
#include "testing/figure_model.h"

namespace {

namespace s = mshape::synth;

// The pose grid: each pose on the mean body, from a 30° yaw, framed so that
// a 2.3 m region centred 0.2 m below the pelvis fills the tile (raised
// arms and feet both fit).
void write_pose_grid(const s::PoseSamplerOptions& opt, mshape::body::BodyModel& model, int n,
                     int cols, int tile, const std::string& dir) {
  s::PoseSampler sampler(opt);
  const auto faces_t = model->faces().to(torch::kInt32).contiguous();
  const std::vector<int32_t> faces(faces_t.data_ptr<int32_t>(),
                                   faces_t.data_ptr<int32_t>() + faces_t.numel());
  const int64_t F = faces_t.size(0);
  float view[3];
  s::yaw_pitch_roll_to_axis_angle(30.0 * M_PI / 180.0, 0.0, 0.0, view);
  std::vector<std::vector<uint8_t>> tiles;
  std::ofstream names(dir + "/pose_grid.txt");
  for (int i = 0; i < n; ++i) {
    mshape::Rng rng(0, mshape::stream_id("pose_grid"), uint64_t(i));
    float p[s::kPoseDim];
    const s::PoseFamily fam = sampler.sample_family_id(rng);  // = sampler.sample()
    sampler.sample_family(fam, rng, p);
    names << s::pose_family_name(fam) << (i % cols == cols - 1 ? "\n" : " ");
    std::copy(view, view + 3, p);
    const auto pose = torch::from_blob(p, {1, s::kPoseDim}, torch::kFloat32).clone();
    torch::NoGradGuard ng;
    const auto out = model->forward(torch::zeros({1, model->num_betas()}), pose.slice(1, 3),
                                    pose.slice(1, 0, 3));
    const auto v = out.vertices[0].to(torch::kFloat32).contiguous();
    const int64_t V = v.size(0);
    std::vector<float> cam(V * 3);
    const double dist = 6.0, t[3] = {0.0, -0.2, dist};
    mshape::render::cam_from_body(v.data_ptr<float>(), V, t, cam.data());
    const auto camera = mshape::render::Camera::centred(tile * dist / 2.3, tile, tile);
    mshape::render::Fragments frags;
    mshape::render::rasterize(camera, cam.data(), V, faces.data(), F, {}, frags);
    tiles.push_back(
        mshape::render::shade_lambert(frags, cam.data(), V, faces.data(), F, {}, nullptr));
  }
  int w = 0, h = 0;
  const auto grid = mshape::render::tile_grid(tiles, tile, tile, cols, 2, {200, 200, 200}, &w, &h);
  const std::string path = dir + "/pose_grid.png";
  mshape::io::save_png(path, grid.data(), w, h, 3);
  spdlog::info("wrote {} ({} poses, {}x{} px) and pose_grid.txt", path, n, w, h);
}

// Std of every pose dimension over n samples (dimension, joint, axis, std).
void write_pose_std(const s::PoseSamplerOptions& opt, int n, const std::string& dir) {
  s::PoseSampler sampler(opt);
  std::vector<double> sum(s::kPoseDim, 0.0), sq(s::kPoseDim, 0.0);
  for (int i = 0; i < n; ++i) {
    mshape::Rng rng(0, mshape::stream_id("pose_std"), uint64_t(i));
    float p[s::kPoseDim];
    sampler.sample(rng, p);
    for (int k = 0; k < s::kPoseDim; ++k) {
      sum[k] += p[k];
      sq[k] += double(p[k]) * p[k];
    }
  }
  static const char* kJoints[s::kSmplJoints] = {
      "global",  "l_hip",    "r_hip",    "spine1",  "l_knee",     "r_knee",
      "spine2",  "l_ankle",  "r_ankle",  "spine3",  "l_foot",     "r_foot",
      "neck",    "l_collar", "r_collar", "head",    "l_shoulder", "r_shoulder",
      "l_elbow", "r_elbow",  "l_wrist",  "r_wrist", "l_hand",     "r_hand"};
  const std::string path = dir + "/pose_std.csv";
  std::ofstream f(path);
  f << "dim,joint,axis,std\n";
  for (int k = 0; k < s::kPoseDim; ++k) {
    const double m = sum[k] / n;
    f << k << "," << kJoints[k / 3] << ","
      << "xyz"[k % 3] << "," << std::sqrt(std::max(0.0, sq[k] / n - m * m)) << "\n";
  }
  spdlog::info("wrote {} ({} samples)", path, n);
}

}  // namespace

int main(int argc, char** argv) {
  mshape::Cli cli("synth_preview", "Writes a PNG grid of synthetic training samples.");
  std::string out = "synth_preview", config, body_model, level = "info";
  std::vector<std::string> sets;
  int n = 16, cols = 4, poses = 0, pose_std = 0, tile = 96;
  int64_t first = 0;
  cli.add_option("--out", out, "output folder (writes synth_grid.png)")->type_name("DIR");
  cli.add_option("--n", n, "number of samples");
  cli.add_option("--first", first, "index of the first sample");
  cli.add_option("--cols", cols, "tiles per row");
  cli.add_option("--poses", poses, "write pose_grid.png of this many sampler poses instead");
  cli.add_option("--tile", tile, "pose grid tile size in pixels");
  cli.add_option("--pose-std", pose_std, "write pose_std.csv over this many sampler poses instead");
  mshape::add_config_options(cli, &config, &sets, "training config (its body_model and synth keys are used)",
                             "--set synth.resolution=128");
  cli.add_option("--body-model", body_model, "SMPL-format npz, or 'figure'")->type_name("PATH");
  cli.add_option("--log-level", level, "trace, debug, info, warn, error")->type_name("LEVEL");
  cli.parse_or_exit(argc, argv);
  try {
    mshape::init_logging({level, ""});
    mshape::pipeline::TrainOptions cfg;
    mshape::io::load_config(cfg, config, sets);
    if (!body_model.empty()) cfg.body_model = body_model;
    // The default model not built yet (setup.sh builds it): the capsule figure.
    if (cfg.body_model == mshape::body::kDefaultBodyModelPath &&
        !std::filesystem::exists(cfg.body_model)) {
      spdlog::warn("{} not built yet: previewing the capsule figure", cfg.body_model);
      cfg.body_model = "figure";
    }
    MSHAPE_CHECK(n > 0 && cols > 0, "synth_preview: --n and --cols must be > 0");
    MSHAPE_CHECK(poses >= 0 && pose_std >= 0 && tile > 0,
                 "synth_preview: --poses and --pose-std must be >= 0, --tile > 0");
    if (poses > 0 || pose_std > 0) {
      std::filesystem::create_directories(out);
      if (pose_std > 0) write_pose_std(cfg.synth.pose_sampler, pose_std, out);
      if (poses > 0) {
        auto model = mshape::synth::load_generator_body_model(cfg.body_model, 10);
        write_pose_grid(cfg.synth.pose_sampler, model, poses, cols, tile, out);
      }
      return 0;
    }
    auto model = mshape::synth::load_generator_body_model(cfg.body_model, cfg.synth.num_betas);
    mshape::synth::SynthGenerator gen(cfg.synth, model);
    const auto recs = gen.generate_records(first, n, 0);
    const std::string path = (std::filesystem::path(out) / "synth_grid.png").string();
    mshape::synth::write_preview_grid(recs, path, cols);
    spdlog::info("wrote {} ({} samples from {}, {}x{} px, body model {})", path, n, first,
                 cfg.synth.encoding.resolution, cfg.synth.encoding.resolution, cfg.body_model);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "synth_preview: %s\n", e.what());
    return 1;
  }
  return 0;
}
