// export_model --checkpoint RUN_OR_STEP.pt [MORE ...] --out F [--fp16]
// Turns a training checkpoint (or a run folder: its latest checkpoint) into a
// self-describing model file (lib/pipeline/model_file.h). Given several, it
// writes the mean of their weights (pipeline::average_models).

#include <c10/util/Exception.h>
#include <spdlog/spdlog.h>

#include <exception>
#include <string>
#include <vector>

#include "core/app.h"
#include "core/cli.h"
#include "core/device.h"
#include "core/log.h"
#include "pipeline/model_file.h"

int main(int argc, char** argv) {
  std::vector<std::string> checkpoints;
  std::string out;
  bool fp16 = false;
  mshape::Cli args("export_model",
                   "Write a trained-model file from a training checkpoint or run folder.");
  args.add_option("--checkpoint", checkpoints,
                  "RUN folder, RUN/checkpoints/step_XXXXXXXX.pt or model file; several: the mean "
                  "of their weights (same network and proxy encoding)")
      ->type_name("F")
      ->expected(1, -1);
  args.add_option("--out", out, "model file to write, e.g. data/checkpoints/default.pt")
      ->type_name("F");
  args.add_flag("--fp16", fp16, "store weights as float16 (half the size; float32 again at load)");
  args.parse_or_exit(argc, argv);
  return mshape::run_guarded([&] {
    mshape::init_logging({});
    if (checkpoints.empty() || out.empty()) {
      spdlog::error("export_model: --checkpoint and --out are required");
      return 2;
    }
    std::vector<mshape::pipeline::LoadedModel> models;
    for (const auto& c : checkpoints)
      models.push_back(mshape::pipeline::load_model_file(c, c10::Device(c10::kCPU)));
    auto m = mshape::pipeline::average_models(std::move(models));
    if (m.info.source.empty()) m.info.source = m.path;
    mshape::pipeline::save_model_file(out, m.net, m.network, m.info, fp16);
    return 0;
  });
}
