// `bench synth`: synthetic training-data throughput (samples/s) with every
// augmentation on at the paper's probabilities, at several resolutions, on
// one thread and on all, for the SMPL-size capsule figure (6890 vertices,
// 13.7k faces, pose blend shapes) and the open body model when built. Also a
// per-stage split on one thread: body forward (batched LBS) vs per-sample
// render + augment + proxy.
//
//   bench synth [--seconds S] [--res 256,128] [--batch B] [--models figure,open]
//               [--threads N]

#include "bench_synth.h"
#include "bench_common.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "body/default_model.h"
#include "core/cli.h"
#include "core/error.h"
#include "core/threads.h"
#include "core/timer.h"
#include "synth/generator.h"
#include "testing/figure_model.h"

namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

// Samples/s of generate() on the calling thread (torch at one thread).
double single_thread_rate(const mshape::synth::SynthGenerator& gen, int batch, double seconds) {
  gen.generate(0, batch, 1);  // warm-up
  int64_t n = 0;
  const mshape::Timer t0;
  int64_t next = batch;
  while (t0.seconds() < seconds || n == 0) {
    gen.generate(next, batch, 1);
    next += batch;
    n += batch;
  }
  return n / t0.seconds();
}

// Samples/s delivered by a SynthProducer with `workers` workers.
double producer_rate(std::shared_ptr<const mshape::synth::SynthGenerator> gen, int batch,
                     int workers, double seconds) {
  mshape::synth::ProducerOptions po;
  po.batch_size = batch;
  po.num_workers = workers;
  po.prefetch = 2 * workers;
  mshape::synth::SynthProducer prod(gen, po);
  mshape::synth::SynthBatch b;
  for (int i = 0; i < workers; ++i) prod.next(b);  // warm-up
  int64_t n = 0;
  const mshape::Timer t0;
  while (t0.seconds() < seconds || n == 0) {
    prod.next(b);
    n += b.size();
  }
  return n / t0.seconds();
}

}  // namespace

int bench_synth_main(const std::vector<std::string>& args) {
  mshape::Cli cli("bench synth", "Synthetic training-data throughput (samples/s).");
  double seconds = 3.0;
  std::string res_list = "256,128", models = "figure,open";
  int batch = 32, threads = 0;
  cli.add_option("--seconds", seconds, "measuring time per configuration");
  cli.add_option("--res", res_list, "comma-separated resolutions")->type_name("LIST");
  cli.add_option("--batch", batch, "samples per generate() call / producer batch");
  cli.add_option("--models", models, "comma-separated: figure (SMPL-size), open, or npz paths")
      ->type_name("LIST");
  cli.add_option("--threads", threads, "workers for the all-threads run (0 = all cores)");
  if (const int rc = mshape::bench::parse_args(cli, args, "bench synth"); rc >= 0) return rc;
  const int all = threads > 0 ? threads : mshape::hardware_threads();
  // Workers each run torch ops; one intra-op thread each avoids oversubscription.
  mshape::set_num_threads(1, 1);

  std::printf(
      "| body model | V | F | res | 1 thread (samples/s) | body fwd | render+aug | "
      "%d workers (samples/s) |\n|---|---|---|---|---|---|---|---|\n",
      all);
  for (const std::string& m : split(models)) {
    std::string spec = m;
    if (m == "open") {
      spec = mshape::body::kDefaultBodyModelPath;
      if (!std::filesystem::exists(spec)) {
        spdlog::warn("bench synth: {} not built (run build_body_model); skipped", spec);
        continue;
      }
    }
    auto model = mshape::synth::load_generator_body_model(spec, 10);
    for (const std::string& rs : split(res_list)) {
      mshape::synth::SynthOptions o;  // paper defaults: every augmentation on
      o.encoding.resolution = std::stoi(rs);
      auto gen = std::make_shared<mshape::synth::SynthGenerator>(o, model);
      const double one = single_thread_rate(*gen, batch, seconds);
      // Stage split: the batched body forward alone.
      double fwd_ms = 0;
      {
        torch::NoGradGuard ng;
        auto betas = torch::randn({batch, 10});
        auto pose = torch::randn({batch, 69}) * 0.2;
        auto go = torch::randn({batch, 3}) * 0.2;
        model->forward(betas, pose, go);
        const int reps = 5;
        const mshape::Timer t0;
        for (int i = 0; i < reps; ++i) model->forward(betas, pose, go);
        fwd_ms = t0.seconds() / (reps * batch) * 1e3;
      }
      const double total_ms = 1e3 / one;
      const double many = all > 1 ? producer_rate(gen, batch, all, seconds) : one;
      std::printf("| %s | %lld | %lld | %s² | %.0f | %.2f ms | %.2f ms | %.0f |\n", m.c_str(),
                  (long long)gen->num_vertices(), (long long)gen->num_faces(), rs.c_str(), one,
                  fwd_ms, total_ms - fwd_ms, many);
      std::fflush(stdout);
    }
  }
  return 0;
}
