#include "bench_body_layer.h"

#include <spdlog/spdlog.h>
#include <torch/cuda.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>

#include "body/body_model.h"
#include "core/device.h"
#include "core/error.h"
#include "core/threads.h"
#include "core/timer.h"
#include "testing/random_model.h"

namespace mshape::body {

void BodyBenchOptions::check() const {
  MSHAPE_CHECK(!batches.empty(), "batches: empty");
  for (int b : batches) MSHAPE_CHECK(b > 0, "batches: must be positive, got ", b);
  for (int t : threads) MSHAPE_CHECK(t > 0, "threads: must be positive, got ", t);
  MSHAPE_CHECK(dtype == "float32" || dtype == "float64",
               "dtype: expected float32 or float64, got '", dtype, "'");
  MSHAPE_CHECK(min_time_s > 0, "min_time_s: must be positive");
  MSHAPE_CHECK(repeats > 0, "repeats: must be positive");
  MSHAPE_CHECK(full || joints_only, "bench: neither full nor joints_only selected");
}

namespace {

// Median seconds per call of fn(), after warm-up, over `repeats` samples of
// n calls each, n chosen so that all samples take about min_time in total.
double time_per_call(const std::function<void()>& fn, double min_time, int repeats) {
  const Timer t0;
  int warm = 0;
  while (warm < 3 || (t0.seconds() < 0.05 && warm < 100)) {
    fn();
    ++warm;
  }
  const double est = t0.seconds() / warm;
  const int n = std::max(1, static_cast<int>(std::ceil(min_time / repeats / std::max(est, 1e-9))));
  std::vector<double> samples;
  for (int r = 0; r < repeats; ++r) {
    const Timer t;
    for (int i = 0; i < n; ++i) fn();
    samples.push_back(t.seconds() / n);
  }
  std::sort(samples.begin(), samples.end());
  return samples[samples.size() / 2];
}

}  // namespace

std::vector<BodyBenchResult> run_body_benchmark(
    const BodyBenchOptions& options, const std::function<void(const BodyBenchResult&)>& report) {
  options.check();
  BodyModelData data;
  if (options.model_path.empty()) {
    data = random_body_model({});
  } else {
    data = load_body_model(options.model_path, 10);
  }
  BodyModelOptions mo;
  mo.coco_joints = options.coco_joints;
  BodyModel model(data, mo);
  const auto dtype = options.dtype == "float64" ? torch::kFloat64 : torch::kFloat32;
  const c10::Device device = resolve_device(options.device);
  model->to(device, dtype);
  // Device work is asynchronous: a timed call ends when the device is done.
  const auto sync = [&] {
    if (device.is_cuda()) torch::cuda::synchronize();
  };
  spdlog::info("bench body: {} (V={}, F={}, betas={}, pose blend shapes {}), {}", data.source,
               data.num_vertices(), data.num_faces(), model->num_betas(),
               model->has_pose_blendshapes() ? "on" : "off", options.dtype);

  std::vector<int> threads = options.threads;
  if (threads.empty()) {
    threads = {1};
    if (hardware_threads() > 1) threads.push_back(hardware_threads());
  }
  std::vector<BodyBenchResult> results;
  auto opts = torch::TensorOptions().dtype(dtype).device(device);
  for (int nt : threads) {
    // Torch intra-op and OpenBLAS pools both get nt threads, so "1 thread"
    // really is one core.
    set_num_threads(nt, nt);
    for (int batch : options.batches) {
      torch::manual_seed(0);
      auto betas = torch::randn({batch, model->num_betas()}, opts) * 0.5;
      auto pose = torch::randn({batch, 72}, opts) * 0.3;
      auto body_pose = pose.narrow(1, 3, 69).contiguous();
      auto orient = pose.narrow(1, 0, 3).contiguous();
      for (const char* mode : {"full", "joints"}) {
        const bool full = std::string(mode) == "full";
        if ((full && !options.full) || (!full && !options.joints_only)) continue;
        auto run = [&](const at::Tensor& b, const at::Tensor& p, const at::Tensor& o) {
          return full ? model(b, p, o) : model->forward_joints(b, p, o);
        };
        auto add = [&](const char* pass, double t) {
          BodyBenchResult r{pass, mode, batch, nt, batch / t, t * 1e3, device.str()};
          results.push_back(r);
          if (report) report(r);
        };
        add("forward", time_per_call(
                           [&] {
                             torch::NoGradGuard ng;
                             auto out = run(betas, body_pose, orient);
                             sync();
                           },
                           options.min_time_s, options.repeats));
        if (!options.backward) continue;
        auto b = betas.clone().requires_grad_(true);
        auto p = body_pose.clone().requires_grad_(true);
        auto o = orient.clone().requires_grad_(true);
        add("forward+backward", time_per_call(
                                    [&] {
                                      auto out = run(b, p, o);
                                      // Full: like the smplx peer, sum of vertices.
                                      auto loss = full ? out.vertices.sum() : out.joints.sum();
                                      if (!full && out.coco_joints.defined())
                                        loss = loss + out.coco_joints.sum();
                                      loss.backward();
                                      sync();
                                    },
                                    options.min_time_s, options.repeats));
      }
    }
  }
  return results;
}

}  // namespace mshape::body
