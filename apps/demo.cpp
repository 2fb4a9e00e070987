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
  mshape::ArgParser args("demo",
                         "3D body shape and pose with uncertainty from a group of photos of one "
                         "person: per-image pictures, the fused shape as OBJ/PLY, measurements, "
                         "results.json and index.html in --out.");
  args.repeated("images", &images, "a folder of photos or photo files (repeatable)", "DIR|FILE");
  args.option("checkpoint", &checkpoint,
              std::string("trained model file (default ") + mshape::demo::kDefaultCheckpoint + ")",
              "FILE");
  args.option("out", &out_dir, "output folder", "DIR");
  args.option("height-cm", &height_cm, "the person's height: tape measurements scaled to it", "H");
  args.option("front-end", &front_end, "embedded (detectors, default) or files", "TYPE");
  args.option("keypoints", &keypoints, "files front end: COCO keypoint JSON or OpenPose folder",
              "PATH");
  args.option("masks", &masks, "files front end: folder of <stem>.png masks", "DIR");
  args.option("config", &config_path, "YAML config (see lib/demo/session.h)", "FILE");
  args.repeated("set", &overrides, "override a config key, e.g. --set demo.uncertainty_samples=50",
                "KEY=VALUE");
  args.positional_list("more", &more, "more photos or folders (after --images)");
  args.parse(argc, argv);
  images.insert(images.end(), more.begin(), more.end());
  if (images.empty()) {
    std::fprintf(stderr, "demo: no images given (--images DIR|FILES...)\n%s\n",
                 args.usage().c_str());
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
