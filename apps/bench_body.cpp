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
#include <fstream>
#include <sstream>

#include "bench_body_layer.h"
#include "core/cli.h"
#include "core/memory.h"
#include "core/threads.h"

namespace {

std::vector<int> parse_int_list(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::stoi(item));
  return out;
}

std::string first_line_with(const std::string& path, const std::string& prefix) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line))
    if (line.rfind(prefix, 0) == 0) {
      auto p = line.find(':');
      return p == std::string::npos ? line : line.substr(p + 2);
    }
  return "unknown";
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  in >> a >> b >> c;
  return a + " " + b + " " + c;
}

}  // namespace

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
  std::string err;
  const auto r = cli.try_parse(args, &err);
  if (r == mshape::Cli::Result::kHelp) {
    std::printf("%s", cli.help().c_str());
    return 0;
  }
  if (r == mshape::Cli::Result::kError) {
    std::fprintf(stderr, "bench body: %s\n%s", err.c_str(), cli.usage().c_str());
    return 2;
  }
  if (threads > 0) o.threads = {threads};
  o.batches = parse_int_list(batches);
  o.backward = !no_backward;
  if (only == "full") o.joints_only = false;
  if (only == "joints") o.full = false;
  // The apps (train, eval, demo) keep freed memory (runtime.keep_freed_memory).
  const bool kept = !glibc_heap && mshape::keep_freed_memory();
  std::printf("# machine: cpu=\"%s\" cores=%d loadavg=\"%s\" heap=%s\n",
              first_line_with("/proc/cpuinfo", "model name").c_str(), mshape::hardware_threads(),
              load_average().c_str(), kept ? "kept" : "glibc-default");
  std::fflush(stdout);
  mshape::body::run_body_benchmark(o, [](const mshape::body::BodyBenchResult& x) {
    std::printf("body pass=%s mode=%s batch=%d threads=%d bodies_per_s=%.1f ms_per_call=%.3f%s\n",
                x.pass.c_str(), x.mode.c_str(), x.batch, x.threads, x.bodies_per_s, x.ms_per_call,
                x.device == "cpu" ? "" : (" device=" + x.device).c_str());
    std::fflush(stdout);
  });
  std::printf("# loadavg after: \"%s\"\n", load_average().c_str());
  return 0;
}
