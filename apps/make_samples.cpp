// make_samples [--model PATH] [--out DIR]
//              [--ssp3d-fixture DIR] [--pw3d-fixture DIR] [--fixture-seed N]
// Regenerates data/samples/ (lib/demo/samples.h): four renders of one open
// body model subject with masks and COCO keypoints. Deterministic: the same
// model file gives the same bytes.
//
// --ssp3d-fixture / --pw3d-fixture write, instead, a small SSP-3D folder
// (labels.npz, images/, silhouettes/) or a 3DPW folder in SPIN's layout
// (3dpw_test.npz without 2D joints unless --pw3d-joints, imageFiles/,
// J_regressor_h36m.npy), both
// rendered from the body model (lib/testing/fixtures.h), for running
// `eval --dataset ssp3d|3dpw` end to end without the real data.

#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>

#include "body/body_model.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "core/cli.h"
#include "core/log.h"
#include "testing/fixtures.h"
#include "demo/samples.h"

int main(int argc, char** argv) {
  std::string model_path = mshape::body::kDefaultBodyModelPath, out_dir = "data/samples";
  std::string ssp3d_dir, pw3d_dir;
  int64_t seed = 0;
  bool pw3d_joints = false;
  mshape::Cli args("make_samples",
                   "Renders the embedded sample group (data/samples/), or SSP-3D / 3DPW "
                   "fixtures in the real layouts.");
  args.add_option("--model", model_path, "SMPL-format npz (built if missing)")->type_name("PATH");
  args.add_option("--out", out_dir, "output folder")->type_name("DIR");
  args.add_option("--ssp3d-fixture", ssp3d_dir, "write an SSP-3D fixture (4 subjects x 4 images)")
      ->type_name("DIR");
  args.add_option("--pw3d-fixture", pw3d_dir, "write a 3DPW fixture in SPIN's layout (12 samples)")
      ->type_name("DIR");
  args.add_option("--fixture-seed", seed, "seed of the fixtures' bodies and poses");
  args.add_flag("--pw3d-joints", pw3d_joints,
                "also write SPIN's `part` 2D joints into the 3DPW npz (for proxies=dataset)");
  args.parse_or_exit(argc, argv);
  try {
    mshape::init_logging({});
    if (!std::filesystem::exists(model_path)) {
      spdlog::info("{} not found: building the open body model", model_path);
      mshape::body::save_open_body_model(model_path, mshape::body::build_open_body_model());
    }
    if (!ssp3d_dir.empty() || !pw3d_dir.empty()) {
      mshape::body::BodyModelOptions bo;
      bo.model_path = model_path;
      mshape::body::BodyModel body(bo);
      if (!ssp3d_dir.empty()) {
        mshape::data::Ssp3dFixtureOptions so;
        so.images_per_subject = {4, 4, 4, 4};
        so.seed = uint64_t(seed);
        mshape::data::write_ssp3d_fixture(ssp3d_dir, body, so);
        spdlog::info("wrote the SSP-3D fixture into {}", ssp3d_dir);
      }
      if (!pw3d_dir.empty()) {
        mshape::data::Pw3dFixtureOptions po;
        po.num_samples = 12;
        po.num_sequences = 3;
        po.write_part = pw3d_joints;  // SPIN's 3dpw_test.npz has none
        po.seed = uint64_t(seed);
        mshape::data::write_pw3d_fixture(pw3d_dir, body, po);
        spdlog::info("wrote the 3DPW fixture into {}", pw3d_dir);
      }
      return 0;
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
