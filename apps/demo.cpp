// demo --images DIR|FILES... [--checkpoint F] [--out DIR] [--height-cm H]
//      [--config F] [--set key=value ...]
// Body shape (fused over the group), each photo's pose and the uncertainty of
// both from a folder of photos of one person (lib/demo/session.h, demo.h).
// Exit status: 0 if at least one image was usable, 1 if none (or on an
// error), 2 for bad arguments.

#include <c10/util/Exception.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "core/app.h"
#include "core/cli.h"
#include "core/error.h"
#include "core/log.h"
#include "demo/session.h"
#include "io/config.h"

int main(int argc, char** argv) {
  std::vector<std::string> images, more, overrides;
  std::string checkpoint, out_dir = "demo_out", config_path, front_end, keypoints, masks;
  double height_cm = -1;
  mshape::Cli args("demo",
                   "3D body shape and pose with uncertainty from a group of photos of one "
                   "person: per-image pictures, the fused shape as OBJ/PLY, measurements, "
                   "results.json and index.html in --out.");
  mshape::add_repeated(args, "--images", &images, "a folder of photos or photo files", "DIR|FILE");
  args.add_option(
          "--checkpoint", checkpoint,
          std::string("trained model file (default ") + mshape::demo::kDefaultCheckpoint + ")")
      ->type_name("FILE");
  args.add_option("--out", out_dir, "output folder")->type_name("DIR");
  args.add_option("--height-cm", height_cm, "the person's height: tape measurements scaled to it")
      ->type_name("H");
  args.add_option("--front-end", front_end, "embedded (detectors, default) or files")
      ->type_name("TYPE");
  args.add_option("--keypoints", keypoints,
                  "files front end: COCO keypoint JSON or OpenPose folder")
      ->type_name("PATH");
  args.add_option("--masks", masks, "files front end: folder of <stem>.png masks")
      ->type_name("DIR");
  mshape::add_config_options(args, &config_path, &overrides, "YAML config (see lib/demo/session.h)",
                             "--set demo.uncertainty_samples=50");
  args.add_option("more", more, "more photos or folders (after --images)")->default_str("");
  args.parse_or_exit(argc, argv);
  images.insert(images.end(), more.begin(), more.end());
  if (images.empty()) {
    std::fprintf(stderr, "demo: no images given (--images DIR|FILES...) (run 'demo --help')\n");
    return 2;
  }
  return mshape::run_guarded([&] {
    mshape::init_logging({});
    mshape::demo::DemoConfig cfg;
    // Command-line shorthands go before --set, so --set wins.
    std::vector<std::string> sets;
    if (!checkpoint.empty()) sets.push_back("checkpoint=" + checkpoint);
    if (height_cm >= 0) sets.push_back("demo.height_cm=" + std::to_string(height_cm));
    if (!front_end.empty()) sets.push_back("front_end.type=" + front_end);
    if (!keypoints.empty()) sets.push_back("front_end.files.keypoints=" + keypoints);
    if (!masks.empty()) sets.push_back("front_end.files.masks=" + masks);
    sets.insert(sets.end(), overrides.begin(), overrides.end());
    mshape::io::load_config(cfg, config_path, sets);
    mshape::init_logging({cfg.runtime.log_level, ""});
    mshape::demo::DemoSession session(cfg);
    const auto res = session.run(images, out_dir);
    spdlog::info("{}", res.timing_summary());
    if (res.usable > 0) {
      spdlog::info("{} of {} image(s) used, {} skipped; open {}/index.html", res.usable, res.inputs,
                   res.skipped.size(), out_dir);
    } else {
      spdlog::error("no usable image: nothing written");
    }
    return mshape::demo::exit_code(res);
  });
}
