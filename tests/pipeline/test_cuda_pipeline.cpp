// The training step, the Predictor and the eval app on CUDA against the CPU.
// Skipped loudly without a GPU ([cuda]; tests/common/cuda.h).

#include "core/torch_api.h"
#include <torch/optim/adam.h>
#include <catch2/catch.hpp>

#include <cstdio>
#include <string>

#include "common/cuda.h"
#include "core/torch_random.h"
#include "eval_fixtures.h"
#include "pipeline/objective.h"
#include "pipeline/predictor.h"
#include "synth/generator.h"

namespace p = mshape::pipeline;
namespace t = mshape::pipeline::test;

namespace {

double rel_diff(const torch::Tensor& a, const torch::Tensor& b) {
  auto x = a.cpu().to(torch::kFloat64), y = b.cpu().to(torch::kFloat64);
  return (x - y).norm().item<double>() / std::max(1e-12, y.norm().item<double>());
}

// float32 on both sides: no TF32 in cuBLAS or cuDNN.
void strict_float32() {
  at::globalContext().setAllowTF32CuBLAS(false);
  at::globalContext().setAllowTF32CuDNN(false);
}

}  // namespace

TEST_CASE("one training step on CUDA equals the CPU step", "[pipeline][cuda]") {
  MSHAPE_REQUIRE_CUDA();
  strict_float32();
  const torch::Device cuda(torch::kCUDA, 0);
  auto body = t::load_body();
  mshape::synth::SynthOptions so;
  so.encoding.resolution = 32;
  mshape::synth::SynthGenerator gen(so, body);
  const auto batch = gen.generate(0, 4, 1);
  mshape::model::LossOptions lo;
  lo.num_samples = 2;

  std::vector<torch::Tensor> grads[2], after[2];
  double losses[2] = {0, 0};
  for (int k = 0; k < 2; ++k) {
    const torch::Device dev = k == 0 ? torch::Device(torch::kCPU) : cuda;
    torch::manual_seed(11);  // the same initial weights on both devices
    mshape::model::DistributionNetwork net(t::tiny_network());
    net->to(dev);
    net->train();
    mshape::body::BodyModel b(body->data(), mshape::body::BodyModelOptions{});
    b->to(dev);
    torch::optim::Adam opt(net->parameters(), torch::optim::AdamOptions(1e-3));
    p::Targets tg{batch.pose.to(dev), batch.betas.to(dev), batch.global_orient.to(dev),
                  batch.joints2d.to(dev), batch.visibility.to(dev)};
    auto pred = net->forward(batch.proxy.to(dev));
    // A CPU generator draws the same noise for both devices (model/losses.h).
    auto terms = p::compute_objective(pred, tg, *b, lo, mshape::make_cpu_generator(7));
    losses[k] = terms.total.item<double>();
    terms.total.backward();
    for (auto& q : net->parameters()) grads[k].push_back(q.grad().cpu().clone());
    opt.step();
    for (auto& q : net->parameters()) after[k].push_back(q.detach().cpu().clone());
  }
  CHECK(losses[1] == Approx(losses[0]).epsilon(1e-4));
  for (size_t i = 0; i < grads[0].size(); ++i) {
    CAPTURE(i);
    if (grads[0][i].norm().item<double>() > 1e-6) CHECK(rel_diff(grads[1][i], grads[0][i]) < 1e-3);
    // Adam's first step moves each weight by about lr: equal to a small part of it.
    CHECK((after[1][i] - after[0][i]).abs().max().item<double>() < 2e-4);
  }
}

TEST_CASE("the Predictor on CUDA equals the CPU one", "[pipeline][cuda]") {
  MSHAPE_REQUIRE_CUDA();
  strict_float32();
  auto on_cpu = p::Predictor::from_checkpoint(t::model_file(), t::body_file(), torch::kCPU);
  auto on_gpu = p::Predictor::from_checkpoint(t::model_file(), t::body_file(),
                                              torch::Device(torch::kCUDA, 0));
  torch::manual_seed(2);
  const auto proxies = torch::rand({3, 18, t::tiny_info().encoding.resolution,
                                      t::tiny_info().encoding.resolution});
  const auto a = on_cpu->predict(proxies), b = on_gpu->predict(proxies);
  CHECK(rel_diff(b.shape_mean, a.shape_mean) < 1e-4);
  CHECK(rel_diff(b.pose_mean, a.pose_mean) < 1e-4);
  CHECK(rel_diff(b.shape_log_var, a.shape_log_var) < 1e-4);
  CHECK(rel_diff(b.cam, a.cam) < 1e-4);
}

#ifdef MSHAPE_EVAL_BIN
TEST_CASE("eval accepts runtime.device=cuda", "[pipeline][cuda][app]") {
  MSHAPE_REQUIRE_CUDA();
  mshape::test::TempDir dir;
  const std::string cmd = std::string(MSHAPE_EVAL_BIN) + " --dataset synthetic --data-root " +
                          dir.sub("set") + " --out " + dir.sub("o") + " --checkpoint " +
                          t::model_file() + " --set body_model=" + t::body_file() +
                          " --set runtime.device=cuda --set runtime.log_level=info" +
                          " --set allow_body_model_mismatch=true --set proxies=dataset" +
                          " --set synthetic.num_bodies=2 --set synthetic.synth.resolution=32 2>&1";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  REQUIRE(pipe != nullptr);
  std::string out;
  char buf[4096];
  while (size_t n = std::fread(buf, 1, sizeof buf, pipe)) out.append(buf, n);
  const int status = ::pclose(pipe);
  INFO(out);
  CHECK(status == 0);
  CHECK_THAT(out, Catch::Matchers::Contains("device: cuda:0"));
}
#endif
