// make_samples [--model PATH] [--out DIR]
// Regenerates data/samples/ (lib/demo/samples.h): four renders of one open
// body model subject with masks and COCO keypoints. Deterministic: the same
// model file gives the same bytes.

#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>

#include "body/body_model.h"
#include "body/model_data.h"
#include "body/open_model.h"
#include "core/cli.h"
#include "core/log.h"
#include "demo/samples.h"

int main(int argc, char** argv) {
  std::string model_path = mshape::body::kDefaultBodyModelPath, out_dir = "data/samples";
  mshape::ArgParser args("make_samples", "Renders the embedded sample group (data/samples/).");
  args.option("model", &model_path, "SMPL-format npz (built if missing)", "PATH");
  args.option("out", &out_dir, "output folder", "DIR");
  args.parse(argc, argv);
  try {
    mshape::init_logging({});
    if (!std::filesystem::exists(model_path)) {
      spdlog::info("{} not found: building the open body model", model_path);
      mshape::body::save_open_body_model(model_path, mshape::body::build_open_body_model());
    }
    mshape::body::BodyModel body(mshape::body::load_body_model(model_path, 10),
                                 mshape::body::BodyModelOptions());
    const auto paths =
        mshape::demo::write_sample_group(out_dir, mshape::demo::render_sample_group(*body));
    for (const auto& p : paths) spdlog::info("wrote {}", p);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_samples: %s\n", e.what());
    return 1;
  }
}
