// `bench demo`: the demo end to end (decode, front end, network, refinement, uncertainty,
// outputs) in images/s with the per-stage split, on a fixed thread count, and
// the fit measure (demo/fit.h: joint distance, silhouette IoU; image means).
// The session (model, body model, detectors) is loaded once; one warm-up run,
// then --repeat timed runs over the whole group; per-stage means per image.
//
//   bench demo [--images DIR] [--threads 2] [--repeat 3] [--checkpoint F]
//              [--front-end embedded|files --keypoints F --masks DIR] [--set k=v ...]

#include "bench_demo.h"
#include "bench_common.h"

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "core/cli.h"
#include "demo/session.h"
#include "io/config.h"

int bench_demo_main(const std::vector<std::string>& args) {
  mshape::Cli cli("bench demo", "Demo throughput (images/s) with a per-stage split.");
  std::string images = "data/samples", checkpoint, front_end, keypoints, masks;
  std::string out = (std::filesystem::temp_directory_path() / "mshape_bench_demo").string();
  std::vector<std::string> sets;
  int threads = 2, repeat = 3;
  cli.add_option("--images", images, "folder of photos")->type_name("DIR");
  cli.add_option("--threads", threads, "torch threads (the target is 2)");
  cli.add_option("--repeat", repeat, "timed runs over the group");
  cli.add_option("--checkpoint", checkpoint, "model file (default data/checkpoints/default.pt)")
      ->type_name("FILE");
  cli.add_option("--front-end", front_end, "embedded or files")->type_name("TYPE");
  cli.add_option("--keypoints", keypoints, "files front end: keypoint JSON")->type_name("PATH");
  cli.add_option("--masks", masks, "files front end: mask folder")->type_name("DIR");
  cli.add_option("--out", out, "scratch output folder")->type_name("DIR");
  mshape::add_repeated(cli, "--set", &sets, "override a demo config key", "KEY=VALUE");
  if (const int rc = mshape::bench::parse_args(cli, args, "bench demo"); rc >= 0) return rc;
  if (repeat < 1) {
    std::fprintf(stderr, "bench demo: --repeat must be >= 1\n%s", cli.usage().c_str());
    return 2;
  }
  std::vector<std::string> all = {"runtime.threads=" + std::to_string(threads)};
  if (!checkpoint.empty()) all.push_back("checkpoint=" + checkpoint);
  if (!front_end.empty()) all.push_back("front_end.type=" + front_end);
  if (!keypoints.empty()) all.push_back("front_end.files.keypoints=" + keypoints);
  if (!masks.empty()) all.push_back("front_end.files.masks=" + masks);
  all.insert(all.end(), sets.begin(), sets.end());
  mshape::demo::DemoConfig cfg;
  mshape::io::load_config(cfg, "", all);
  cfg.runtime.log_level = "warn";  // one table, not a log per image
  mshape::demo::DemoSession session(cfg);
  session.run({images}, out);  // warm-up (first-call allocations, detector graphs)
  mshape::demo::StageTimes sum;
  double wall = 0;
  int n = 0;
  mshape::demo::FitMeasure fit, refined_fit;  // the same in every run (deterministic): the last
  bool refined = false;
  for (int i = 0; i < repeat; ++i) {
    const auto res = session.run({images}, out);
    fit = res.fit_mean;
    refined_fit = res.refined_fit_mean;
    refined = !res.refined_fit.empty();
    if (res.usable == 0) {
      std::fprintf(stderr, "bench demo: no usable image in %s\n", images.c_str());
      return 1;
    }
    n += res.usable;
    wall += res.wall_seconds;
    sum.decode += res.times.decode;
    sum.front_end += res.times.front_end;
    sum.network += res.times.network;
    sum.refine += res.times.refine;
    sum.uncertainty += res.times.uncertainty;
    sum.outputs += res.times.outputs;
  }
  auto ms = [n](double s) { return 1000 * s / n; };
  std::printf("%s\nthreads %d, %d images x %d runs, %d uncertainty samples\n",
              session.describe().c_str(), threads, n / repeat, repeat,
              cfg.demo.uncertainty_samples);
  std::printf(
      "| images/s | decode | front end | network | refinement | uncertainty | outputs | total "
      "(ms/image) |\n"
      "|---|---|---|---|---|---|---|---|\n");
  std::printf("| %.2f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f | %.1f |\n", n / wall,
              ms(sum.decode), ms(sum.front_end), ms(sum.network), ms(sum.refine),
              ms(sum.uncertainty), ms(sum.outputs), ms(wall));
  // The fit to the detections (demo/fit.h), means over the images.
  std::printf(
      "\n| fit: joint distance (crop side) | detected joints | silhouette IoU |\n"
      "|---|---|---|\n| %.4f | %d | %.3f |\n",
      fit.joint_distance, fit.joint_count, fit.silhouette_iou);
  if (refined)
    std::printf("| refined: %.4f | %d | %.3f |\n", refined_fit.joint_distance,
                refined_fit.joint_count, refined_fit.silhouette_iou);
  return 0;
}
