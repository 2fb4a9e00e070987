// `bench train`: throughput of one training step of the paper's model (ResNet-18
// encoder + distribution head, NLL + rotation + 2D reprojection loss on B
// samples through the body layer's joints-only path, Adam), with a per-stage
// breakdown. By default the inputs are random proxies, like the Python peer
// (shared/peers/peer_train_step.py), so the figure is the network-side cost;
// data generation is measured by `bench synth`. With --data-workers N > 0 the
// batches come from the synthetic generator on N CPU threads (the trainer's
// SynthProducer), and the `data` column and `wait%` (share of the step spent
// waiting for a batch) show whether the device starves. --device cuda times
// on the GPU (each stage ends with a synchronize); proxies are then pinned and
// copied asynchronously, as in the trainer.

#include "bench_train.h"
#include "bench_common.h"

#include <spdlog/spdlog.h>
#include <torch/cuda.h>
#include "core/torch_api.h"
#include <torch/optim/adam.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "body/body_model.h"
#include "core/cli.h"
#include "core/device.h"
#include "core/memory.h"
#include "core/threads.h"
#include "core/timer.h"
#include "model/head.h"
#include "pipeline/objective.h"
#include "synth/generator.h"
#include "testing/random_model.h"

namespace {

struct StageTimes {
  double data = 0, forward = 0, body_loss = 0, backward = 0, optimiser = 0;
  double total() const { return data + forward + body_loss + backward + optimiser; }
};

// A batch on the device: random tensors made once, or the producer's next.
struct BatchSource {
  torch::Tensor proxy;
  mshape::pipeline::Targets targets;
  mshape::synth::SynthProducer* producer = nullptr;
  torch::Device device = torch::kCPU;
  void next() {
    if (!producer) return;
    mshape::synth::SynthBatch b;
    if (!producer->next(b)) throw std::runtime_error("bench train: the producer ran dry");
    const bool cuda = device.is_cuda();
    auto up = [&](const torch::Tensor& t) {
      return cuda ? t.to(device, /*non_blocking=*/true) : t;  // pinned by the producer
    };
    proxy = up(b.proxy);
    targets = {up(b.pose), up(b.betas), up(b.global_orient), up(b.joints2d), up(b.visibility)};
  }
};

StageTimes time_steps(mshape::model::DistributionNetwork& net, mshape::body::BodyModelImpl& body,
                      torch::optim::Adam& opt, BatchSource& src,
                      const mshape::model::LossOptions& loss_opt, int steps) {
  StageTimes t;
  const bool cuda = src.device.is_cuda();
  auto sync = [&] {
    if (cuda) torch::cuda::synchronize();
  };
  for (int i = 0; i < steps; ++i) {
    mshape::Timer t0;
    src.next();
    sync();
    t.data += t0.seconds();
    t0.reset();
    opt.zero_grad();
    auto pred = net->forward(src.proxy);
    sync();
    t.forward += t0.seconds();
    t0.reset();
    auto terms = mshape::pipeline::compute_objective(pred, src.targets, body, loss_opt);
    sync();
    t.body_loss += t0.seconds();
    t0.reset();
    terms.total.backward();
    sync();
    t.backward += t0.seconds();
    t0.reset();
    opt.step();
    sync();
    t.optimiser += t0.seconds();
  }
  t.data /= steps;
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
  int data_workers = 0;
  std::string device_spec = "cpu";
  mshape::Cli p("bench train",
                "Training-step throughput (samples/s) with a per-stage breakdown, on random "
                "proxies and an SMPL-size random body model.");
  p.add_option("--resolutions", resolutions, "comma-separated proxy sizes")->type_name("LIST");
  p.add_option("--threads", thread_list, "comma-separated thread counts")->type_name("LIST");
  p.add_option("--batch", batch, "batch size");
  p.add_option("--samples", samples, "B, reparameterised samples for the 2D loss");
  p.add_option("--steps", steps, "timed steps per configuration");
  p.add_option("--warmup", warmup, "untimed warm-up steps");
  p.add_option("--device", device_spec, "cpu, cuda, cuda:N or auto")->type_name("DEVICE");
  p.add_option("--data-workers", data_workers,
               "0: random proxies; N: batches from the synthetic generator on N threads");
  p.add_flag("--glibc-heap", glibc_heap,
             "keep glibc's default heap policy (what train does with runtime.keep_freed_memory: "
             "false; core/memory.h)");
  if (const int rc = mshape::bench::parse_args(p, args, "bench train"); rc >= 0) return rc;

  const bool kept = !glibc_heap && mshape::keep_freed_memory();
  const torch::Device device = mshape::resolve_device(device_spec);
  torch::manual_seed(0);
  mshape::body::BodyModelOptions bo;
  mshape::body::BodyModel body(mshape::body::random_body_model({}), bo);
  mshape::body::BodyModel body_dev(body->data(), bo);
  body_dev->to(device);
  std::printf(
      "# bench train: batch %d, %d samples, SMPL-size random body (6890 v, 207 pose blend "
      "shapes), joints-only 2D loss, Adam 1e-4, heap: %s, device %s, data: %s\n",
      batch, samples, kept ? "freed memory kept (core/memory.h)" : "glibc default",
      device.str().c_str(),
      data_workers > 0 ? (std::to_string(data_workers) + " generator threads").c_str()
                       : "random proxies");
  std::printf("%-5s %-7s %10s %9s %9s %9s %10s %9s %9s %6s\n", "res", "threads", "samples/s",
              "ms/step", "data", "forward", "body+loss", "backward", "optim", "wait%");
  for (int res : mshape::bench::parse_int_list(resolutions)) {
    for (int threads : mshape::bench::parse_int_list(thread_list)) {
      mshape::set_num_threads(threads);
      mshape::model::DistributionNetwork net(mshape::model::NetworkOptions{});
      net->to(device);
      net->train();
      torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-4));
      BatchSource src;
      src.device = device;
      auto dev = torch::TensorOptions().device(device);
      src.proxy = torch::rand({batch, 18, res, res}).to(device);
      src.targets.pose = (0.3 * torch::randn({batch, 69})).to(device);
      src.targets.betas = torch::randn({batch, 10}).to(device);
      src.targets.global_orient = (0.5 * torch::randn({batch, 3})).to(device);
      src.targets.joints2d = (torch::rand({batch, 17, 2}) * 2 - 1).to(device);
      src.targets.visibility = torch::ones({batch, 17}, dev);
      std::unique_ptr<mshape::synth::SynthProducer> producer;
      if (data_workers > 0) {
        mshape::synth::SynthOptions so;
        so.encoding.resolution = res;
        auto gen = std::make_shared<mshape::synth::SynthGenerator>(so, body);
        mshape::synth::ProducerOptions po;
        po.batch_size = batch;
        po.num_workers = data_workers;
        po.prefetch = std::max(4, 2 * data_workers);
        po.num_batches = warmup + steps;
        po.pin_memory = device.is_cuda();
        producer = std::make_unique<mshape::synth::SynthProducer>(gen, po);
        src.producer = producer.get();
      }
      mshape::model::LossOptions lo;
      lo.num_samples = samples;
      time_steps(net, *body_dev, opt, src, lo, warmup);
      auto st = time_steps(net, *body_dev, opt, src, lo, steps);
      std::printf("%-5d %-7d %10.1f %9.0f %7.0fms %7.0fms %8.0fms %7.0fms %7.0fms %5.1f%%\n", res,
                  threads, batch / st.total(), 1e3 * st.total(), 1e3 * st.data, 1e3 * st.forward,
                  1e3 * st.body_loss, 1e3 * st.backward, 1e3 * st.optimiser,
                  100.0 * st.data / st.total());
      std::fflush(stdout);
    }
  }
  return 0;
}
