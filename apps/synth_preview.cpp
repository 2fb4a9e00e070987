// synth_preview: writes a PNG grid of synthetic training samples (proxy
// channels overlaid, visibility marked) so the generator can be checked by
// eye. Legend in lib/synth/preview.h.
//
//   synth_preview --n 16 --out DIR [--config FILE] [--set synth.KEY=VALUE ...]
//                 [--body-model PATH|figure] [--first I] [--cols C]
#include <spdlog/spdlog.h>

#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include "core/cli.h"
#include "core/error.h"
#include "core/log.h"
#include "core/options.h"
#include "io/config.h"
#include "synth/figure_model.h"
#include "synth/generator.h"
#include "synth/preview.h"

namespace {

// Same as body::kDefaultBodyModelPath (written by build_body_model).
constexpr const char* kOpenBodyModelPath = "data/body_models/open_body_neutral.npz";

struct PreviewConfig {
  std::string body_model;  // empty: the open body model if built, else the capsule figure
  mshape::synth::SynthOptions synth;
  void visit(mshape::OptionsVisitor& v) {
    v.field("body_model", body_model);
    v.field("synth", synth);
  }
  void check() const {}
};

}  // namespace

int main(int argc, char** argv) {
  mshape::ArgParser cli("synth_preview", "Writes a PNG grid of synthetic training samples.");
  std::string out = "synth_preview", config, body_model, level = "info";
  std::vector<std::string> sets;
  int n = 16, cols = 4;
  int64_t first = 0;
  cli.option("out", &out, "output folder (writes synth_grid.png)", "DIR");
  cli.option("n", &n, "number of samples");
  cli.option("first", &first, "index of the first sample");
  cli.option("cols", &cols, "tiles per row");
  cli.option("config", &config, "YAML config with keys body_model and synth", "FILE");
  cli.repeated("set", &sets, "override a config key, e.g. synth.resolution=128", "KEY=VALUE");
  cli.option("body-model", &body_model, "SMPL-format npz, or 'figure'", "PATH");
  cli.option("log-level", &level, "trace, debug, info, warn, error", "LEVEL");
  cli.parse(argc, argv);
  try {
    mshape::init_logging({level, ""});
    PreviewConfig cfg;
    mshape::io::load_config(cfg, config, sets);
    if (!body_model.empty()) cfg.body_model = body_model;
    if (cfg.body_model.empty()) {
      cfg.body_model = std::filesystem::exists(kOpenBodyModelPath) ? kOpenBodyModelPath : "figure";
    }
    MSHAPE_CHECK(n > 0 && cols > 0, "synth_preview: --n and --cols must be > 0");
    auto model = mshape::synth::load_generator_body_model(cfg.body_model, cfg.synth.num_betas);
    mshape::synth::SynthGenerator gen(cfg.synth, model);
    const auto recs = gen.generate_records(first, n, 0);
    const std::string path = (std::filesystem::path(out) / "synth_grid.png").string();
    mshape::synth::write_preview_grid(recs, path, cols);
    spdlog::info("wrote {} ({} samples from {}, {}x{} px, body model {})", path, n, first,
                 cfg.synth.resolution, cfg.synth.resolution, cfg.body_model);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "synth_preview: %s\n", e.what());
    return 1;
  }
  return 0;
}
