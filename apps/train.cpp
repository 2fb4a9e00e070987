// train --config FILE [--set key=value ...] [--resume] [--out DIR]
//       [--world-size N --rank R --master HOST:PORT]
// --resume without --config continues with the run's own OUT/config.yaml.
// Trains the distribution network on synthetic proxies (lib/pipeline/trainer.h).
// Multi-process: start one process per rank with the same config and output
// folder (scripts/train_multiproc.sh does it on one machine).

#include <c10/util/Exception.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "core/app.h"
#include "core/cli.h"
#include "core/error.h"
#include "core/log.h"
#include "io/config.h"
#include "pipeline/trainer.h"

int main(int argc, char** argv) {
  std::string config_path, out_dir = "runs/train";
  std::vector<std::string> overrides;
  bool resume = false;
  mshape::Cli args("train", "Train the probabilistic shape and pose network on synthetic proxies.");
  mshape::add_config_options(args, &config_path, &overrides,
                             "YAML config (configs/smoke.yaml, cpu.yaml, paper.yaml)",
                             "--set optim.lr=3e-4");
  args.add_flag("--resume", resume,
                "continue from OUT/checkpoints/latest (without --config: with OUT/config.yaml)");
  args.add_option("--out", out_dir, "output folder")->type_name("DIR");
  mshape::pipeline::DistributedOptions dist;
  args.add_option("--world-size", dist.world_size, "number of training processes (data parallel)")
      ->type_name("N");
  args.add_option("--rank", dist.rank, "this process's rank, 0..N-1 (rank 0 writes the outputs)")
      ->type_name("R");
  args.add_option("--master", dist.master, "rank 0's rendezvous address")->type_name("HOST:PORT");
  args.add_option("--dist-timeout", dist.timeout_s, "seconds a silent rank is waited for")
      ->type_name("S");
  args.parse_or_exit(argc, argv);
  return mshape::run_guarded([&] {
    mshape::init_logging({});
    mshape::pipeline::TrainOptions options;
    if (resume && config_path.empty()) {
      // The resolved config of the run itself: every key, so no base file is needed.
      config_path = out_dir + "/config.yaml";
      MSHAPE_CHECK(std::filesystem::exists(config_path), config_path,
                   ": not found, so --resume has no config to continue with; pass the run's "
                   "--config (and its --set overrides) or check --out");
    }
    mshape::io::load_config(options, config_path, overrides);
    mshape::init_logging({options.runtime.log_level, ""});
    mshape::pipeline::install_stop_handlers();
    auto result = mshape::pipeline::train(options, out_dir, resume, dist);
    if (result.interrupted) {
      spdlog::info("interrupted: resume with --resume --out {}", out_dir);
    }
    return 0;
  });
}
