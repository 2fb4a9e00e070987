// `bench body`: bodies per second of the SMPL-format body layer, forward (no
// grad) and forward+backward, full mesh and joints-only, at several batch
// sizes on one thread and on all cores.
//
//   bench body [--threads N] [--model PATH] [--batches 1,32,256] [--dtype float32]
//
// Output: a "# machine" line, then one line per configuration, key=value:
//   body pass=forward mode=full batch=32 threads=1 bodies_per_s=1234.5 ms_per_call=25.92

#include "bench_body.h"

#include <spdlog/spdlog.h>

#include <cstdio>

#include "bench_body_layer.h"
#include "bench_common.h"
#include "core/cli.h"
#include "core/memory.h"
#include "core/threads.h"

int bench_body_main(const std::vector<std::string>& args) {
  mshape::Cli cli("bench body", "Body layer throughput (bodies/s).");
  mshape::body::BodyBenchOptions o;
  int threads = 0;
  std::string batches = "1,32,256", only;
  bool no_backward = false, glibc_heap = false;
  cli.add_option("--threads", threads, "measure only this thread count (default: 1 and all cores)");
  cli.add_option("--model", o.model_path, "SMPL-format npz (default: random SMPL-size model)")
      ->type_name("PATH");
  cli.add_option("--batches", batches, "comma-separated batch sizes")->type_name("LIST");
  cli.add_option("--dtype", o.dtype, "float32 or float64")->type_name("DTYPE");
  cli.add_option("--device", o.device, "cpu, cuda, cuda:N or auto")->type_name("DEVICE");
  cli.add_option("--min-time", o.min_time_s, "timed seconds per configuration")->type_name("S");
  cli.add_option("--repeats", o.repeats, "samples per configuration (median reported)");
  cli.add_option("--only", only, "measure only 'full' or 'joints'")->type_name("MODE");
  cli.add_flag("--no-backward", no_backward, "skip forward+backward");
  cli.add_flag("--glibc-heap", glibc_heap,
               "keep glibc's default heap policy instead of the apps' (core/memory.h)");
  if (const int rc = mshape::bench::parse_args(cli, args, "bench body"); rc >= 0) return rc;
  if (threads > 0) o.threads = {threads};
  o.batches = mshape::bench::parse_int_list(batches);
  o.backward = !no_backward;
  if (only == "full") o.joints_only = false;
  if (only == "joints") o.full = false;
  // The apps (train, eval, demo) keep freed memory (runtime.keep_freed_memory).
  const bool kept = !glibc_heap && mshape::keep_freed_memory();
  std::printf("# machine: cpu=\"%s\" cores=%d loadavg=\"%s\" heap=%s\n",
              mshape::bench::cpu_model().c_str(), mshape::hardware_threads(),
              mshape::bench::load_average().c_str(), kept ? "kept" : "glibc-default");
  std::fflush(stdout);
  mshape::body::run_body_benchmark(o, [](const mshape::body::BodyBenchResult& x) {
    std::printf("body pass=%s mode=%s batch=%d threads=%d bodies_per_s=%.1f ms_per_call=%.3f%s\n",
                x.pass.c_str(), x.mode.c_str(), x.batch, x.threads, x.bodies_per_s, x.ms_per_call,
                x.device == "cpu" ? "" : (" device=" + x.device).c_str());
    std::fflush(stdout);
  });
  std::printf("# loadavg after: \"%s\"\n", mshape::bench::load_average().c_str());
  return 0;
}
