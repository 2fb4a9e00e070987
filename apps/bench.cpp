// bench: throughput benchmarks, one subcommand per component.
//
//   bench body [--threads N] [--model PATH] ...   body layer bodies/s
//   bench <subcommand> --help                      options of a subcommand
//
// To add a subcommand: write apps/bench_<name>.{h,cpp} with
// `int bench_<name>_main(const std::vector<std::string>& args)`, add a row to
// kSubcommands below and the source to `bench` in apps/CMakeLists.txt.

#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

#include "bench_body.h"
#include "bench_proxy.h"
#include "bench_demo.h"
#include "bench_keypoints.h"
#include "bench_masks.h"
#include "bench_synth.h"
#include "bench_train.h"
#include "core/error.h"
#include "core/log.h"

namespace {

struct Subcommand {
  const char* name;
  const char* help;
  int (*main)(const std::vector<std::string>& args);
};

const Subcommand kSubcommands[] = {
    {"body", "body layer: bodies/s, forward and forward+backward", bench_body_main},
    {"synth", "synthetic training data: samples/s, all augmentations on", bench_synth_main},
    {"train", "training step: samples/s with a per-stage breakdown", bench_train_main},
    {"proxy", "embedded detectors: ms per image (models, front end)", bench_proxy_main},
    {"demo", "demo end to end: images/s with a per-stage breakdown", bench_demo_main},
    {"keypoints", "front end's keypoint scores against true visibility (renders)",
     bench_keypoints_main},
    {"masks", "front end's person masks against exact silhouettes (renders)", bench_masks_main},
};

void print_usage(FILE* to) {
  std::fprintf(to, "usage: bench SUBCOMMAND [options]   (bench SUBCOMMAND --help)\n");
  for (const auto& s : kSubcommands) std::fprintf(to, "  %-8s %s\n", s.name, s.help);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    print_usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  try {
    mshape::init_logging({});
    for (const auto& s : kSubcommands)
      if (s.name == std::string(argv[1]))
        return s.main(std::vector<std::string>(argv + 2, argv + argc));
    std::fprintf(stderr, "bench: unknown subcommand '%s'\n", argv[1]);
    print_usage(stderr);
    return 2;
  } catch (const mshape::Error& e) {
    std::fprintf(stderr, "bench: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench: %s\n", e.what());
    return 1;
  }
}
