// eval --dataset ssp3d|3dpw|synthetic --data-root DIR [--checkpoint F] [--out DIR]
//      [--config F] [--set key=value ...]
// Evaluates a trained model on the paper's benchmarks (lib/pipeline/evaluate.h)
// and writes results.md, results.json, per_sample.csv, sorted_errors.png and
// the resolved config into the output folder.

#include <c10/util/Exception.h>
#include <spdlog/spdlog.h>

#include <exception>
#include <string>
#include <vector>

#include "core/app.h"
#include "core/cli.h"
#include "core/log.h"
#include "io/config.h"
#include "pipeline/evaluate.h"

int main(int argc, char** argv) {
  std::string config_path, dataset, data_root, checkpoint, out_dir;
  std::vector<std::string> overrides;
  mshape::Cli args("eval",
                   "Evaluate a trained model: SSP-3D (Tables 2/4), 3DPW (Table 5) or the "
                   "synthetic set (Table 1 + calibration).");
  args.add_option("--dataset", dataset, "ssp3d, 3dpw or synthetic (default: synthetic)")
      ->type_name("NAME");
  args.add_option("--data-root", data_root,
                  "dataset folder (synthetic: written there first if missing; default "
                  "data/generated/synthetic_eval)")
      ->type_name("DIR");
  args.add_option(
          "--checkpoint", checkpoint,
          "model file, training checkpoint or run folder (default data/checkpoints/default.pt)")
      ->type_name("F");
  args.add_option("--out", out_dir, "output folder (default out/eval/<dataset>)")->type_name("DIR");
  mshape::add_config_options(args, &config_path, &overrides,
                             "YAML config of EvalOptions (keys as in config.yaml)",
                             "--set ssp3d.num_shuffles=5");
  args.parse_or_exit(argc, argv);
  return mshape::run_guarded([&] {
    mshape::init_logging({});
    // Command-line options are applied as overrides on top of the config file.
    if (!dataset.empty()) overrides.push_back("dataset=" + dataset);
    if (!data_root.empty()) overrides.push_back("data_root=\"" + data_root + "\"");
    if (!checkpoint.empty()) overrides.push_back("checkpoint=\"" + checkpoint + "\"");
    mshape::pipeline::EvalOptions options;
    mshape::io::load_config(options, config_path, overrides);
    mshape::init_logging({options.runtime.log_level, ""});
    if (out_dir.empty()) out_dir = std::string("out/eval/") + mshape::enum_name(options.dataset);
    auto result = mshape::pipeline::run_evaluation(options, out_dir);
    std::printf("%s", result.markdown.c_str());
    return 0;
  });
}
