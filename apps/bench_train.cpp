// `bench train`: throughput of one training step of the paper's model (ResNet-18
// encoder + distribution head, NLL + rotation + 2D reprojection loss on B
// samples through the body layer's joints-only path, Adam), with a per-stage
// breakdown. Inputs are random proxies, like the Python peer
// (shared/peers/peer_train_step.py), so the figure is the network-side cost;
// data generation is measured by `bench synth`.

#include "bench_train.h"

#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "body/body_model.h"
#include "body/random_model.h"
#include "core/cli.h"
#include "core/memory.h"
#include "core/threads.h"
#include "model/head.h"
#include "pipeline/objective.h"

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

struct StageTimes {
  double forward = 0, body_loss = 0, backward = 0, optimiser = 0;
  double total() const { return forward + body_loss + backward + optimiser; }
};

StageTimes time_steps(mshape::model::DistributionNetwork& net, mshape::body::BodyModelImpl& body,
                      torch::optim::Adam& opt, const torch::Tensor& proxy,
                      const mshape::pipeline::Targets& targets,
                      const mshape::model::LossOptions& loss_opt, int steps) {
  StageTimes t;
  for (int i = 0; i < steps; ++i) {
    auto t0 = Clock::now();
    opt.zero_grad();
    auto pred = net->forward(proxy);
    t.forward += seconds_since(t0);
    t0 = Clock::now();
    auto terms = mshape::pipeline::compute_objective(pred, targets, body, loss_opt);
    t.body_loss += seconds_since(t0);
    t0 = Clock::now();
    terms.total.backward();
    t.backward += seconds_since(t0);
    t0 = Clock::now();
    opt.step();
    t.optimiser += seconds_since(t0);
  }
  t.forward /= steps;
  t.body_loss /= steps;
  t.backward /= steps;
  t.optimiser /= steps;
  return t;
}

}  // namespace

int bench_train_main(const std::vector<std::string>& args) {
  std::string resolutions = "128,256", thread_list = "1,2";
  int batch = 32, samples = 8, steps = 3, warmup = 2;
  bool glibc_heap = false;
  mshape::ArgParser p("bench train",
                      "Training-step throughput (samples/s) with a per-stage breakdown, on random "
                      "proxies and an SMPL-size random body model.");
  p.option("resolutions", &resolutions, "comma-separated proxy sizes", "LIST");
  p.option("threads", &thread_list, "comma-separated thread counts", "LIST");
  p.option("batch", &batch, "batch size");
  p.option("samples", &samples, "B, reparameterised samples for the 2D loss");
  p.option("steps", &steps, "timed steps per configuration");
  p.option("warmup", &warmup, "untimed warm-up steps");
  p.flag("glibc-heap", &glibc_heap,
         "keep glibc's default heap policy (what train does with runtime.keep_freed_memory: "
         "false; core/memory.h)");
  std::string error;
  auto r = p.try_parse(args, &error);
  if (r == mshape::ArgParser::Result::kHelp) {
    std::puts(p.help().c_str());
    return 0;
  }
  if (r == mshape::ArgParser::Result::kError) {
    std::fprintf(stderr, "bench train: %s\n%s\n", error.c_str(), p.usage().c_str());
    return 2;
  }
  auto split = [](const std::string& s) {
    std::vector<int> v;
    size_t pos = 0;
    while (pos <= s.size()) {
      size_t e = s.find(',', pos);
      if (e == std::string::npos) e = s.size();
      if (e > pos) v.push_back(std::stoi(s.substr(pos, e - pos)));
      pos = e + 1;
    }
    return v;
  };

  const bool kept = !glibc_heap && mshape::keep_freed_memory();
  torch::manual_seed(0);
  mshape::body::BodyModelOptions bo;
  mshape::body::BodyModel body(mshape::body::random_body_model({}), bo);
  std::printf(
      "# bench train: batch %d, %d samples, SMPL-size random body (6890 v, 207 pose blend "
      "shapes), joints-only 2D loss, Adam 1e-4, heap: %s\n",
      batch, samples, kept ? "freed memory kept (core/memory.h)" : "glibc default");
  std::printf("%-5s %-7s %10s %9s %9s %10s %9s %9s\n", "res", "threads", "samples/s", "ms/step",
              "forward", "body+loss", "backward", "optim");
  for (int res : split(resolutions)) {
    for (int threads : split(thread_list)) {
      mshape::set_num_threads(threads);
      mshape::model::DistributionNetwork net(mshape::model::NetworkOptions{});
      net->train();
      torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-4));
      auto proxy = torch::rand({batch, 18, res, res});
      mshape::pipeline::Targets t;
      t.pose = 0.3 * torch::randn({batch, 69});
      t.betas = torch::randn({batch, 10});
      t.global_orient = 0.5 * torch::randn({batch, 3});
      t.joints2d = torch::rand({batch, 17, 2}) * 2 - 1;
      t.visibility = torch::ones({batch, 17});
      mshape::model::LossOptions lo;
      lo.num_samples = samples;
      time_steps(net, *body, opt, proxy, t, lo, warmup);
      auto st = time_steps(net, *body, opt, proxy, t, lo, steps);
      std::printf("%-5d %-7d %10.1f %9.0f %8.0fms %8.0fms %8.0fms %7.0fms\n", res, threads,
                  batch / st.total(), 1e3 * st.total(), 1e3 * st.forward, 1e3 * st.body_loss,
                  1e3 * st.backward, 1e3 * st.optimiser);
      std::fflush(stdout);
    }
  }
  return 0;
}
