// `bench proxy`: milliseconds per image of the embedded detectors, each TFJS
// graph alone and the whole embedded front end (docs/detectors.md).
//
//   bench proxy [--threads 2] [--models DIR] [--image PATH] [--repeats 10] [--warmup 2]
//
// Output: a "# machine" line, then one line per row, key=value:
//   proxy model=thunder threads=2 median_ms=180.2 min_ms=171.0 cpu_ms=350.1

#include "bench_proxy.h"

#include <cstdio>

#include "core/cli.h"
#include "core/threads.h"
#include "bench_common.h"
#include "bench_detectors.h"

int bench_proxy_main(const std::vector<std::string>& args) {
  mshape::Cli cli("bench proxy", "Embedded detector front end: ms per image.");
  mshape::proxy::DetectorBenchOptions o;
  int threads = 2;
  cli.add_option("--threads", threads, "torch threads (default 2)");
  cli.add_option("--models", o.models_dir, "detector model folder")->type_name("DIR");
  cli.add_option("--image", o.image, "photo for the front-end rows ('' = graphs only)")
      ->type_name("PATH");
  cli.add_option("--repeats", o.repeats, "timed runs per row (median reported)");
  cli.add_option("--warmup", o.warmup, "untimed runs first");
  if (const int rc = mshape::bench::parse_args(cli, args, "bench proxy"); rc >= 0) return rc;
  threads = mshape::set_num_threads(threads);
  std::printf("# machine: cores=%d loadavg=\"%s\"\n", mshape::hardware_threads(),
              mshape::bench::load_average().c_str());
  for (const auto& t : mshape::proxy::bench_detectors(o))
    std::printf("proxy model=%s threads=%d median_ms=%.1f min_ms=%.1f cpu_ms=%.1f\n",
                t.name.c_str(), threads, t.median_ms, t.min_ms, t.cpu_ms);
  std::printf("# loadavg after: \"%s\"\n", mshape::bench::load_average().c_str());
  return 0;
}
