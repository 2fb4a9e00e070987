// The body layer on CUDA (plain torch ops) against the CPU (fused kernels):
// float32 values and gradients to 1e-5. Skipped loudly without a GPU.

#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include "body/body_model.h"
#include "testing/random_model.h"
#include "common/cuda.h"

namespace b = mshape::body;

namespace {

double max_abs(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.cpu().to(torch::kFloat64) - b.cpu().to(torch::kFloat64)).abs().max().item<double>();
}
double scale(const torch::Tensor& a) {
  return std::max(1.0, a.abs().max().item<double>());
}

}  // namespace

TEST_CASE("body layer on CUDA equals CPU in float32, values and gradients", "[body][cuda]") {
  MSHAPE_REQUIRE_CUDA();
  at::globalContext().setAllowTF32CuBLAS(false);  // float32 products, not TF32
  const torch::Device cuda(torch::kCUDA, 0);
  torch::manual_seed(5);
  const auto data = b::random_body_model({});
  b::BodyModelOptions mo;
  b::BodyModel cpu(data, mo), gpu(data, mo);
  gpu->to(cuda);
  const int64_t n = 8;
  const auto betas = torch::randn({n, cpu->num_betas()}) * 0.5;
  const auto pose = torch::randn({n, 69}) * 0.3;
  const auto orient = torch::randn({n, 3}) * 0.5;
  const auto weights = torch::randn({n, data.num_vertices(), 3});
  for (const bool joints_only : {false, true}) {
    CAPTURE(joints_only);
    std::vector<torch::Tensor> grads[2];
    torch::Tensor outs[2];
    int k = 0;
    for (auto* model : {&cpu, &gpu}) {
      const auto dev = k == 0 ? torch::Device(torch::kCPU) : cuda;
      auto bt = betas.to(dev).requires_grad_(true), pt = pose.to(dev).requires_grad_(true),
           ot = orient.to(dev).requires_grad_(true);
      torch::Tensor loss;
      if (joints_only) {
        auto out = (*model)->forward_joints(bt, pt, ot);
        outs[k] = out.joints;
        loss = out.joints.pow(2).sum();
        if (out.coco_joints.defined()) loss = loss + out.coco_joints.sum();
      } else {
        auto out = (*model)(bt, pt, ot);
        outs[k] = out.vertices;
        loss = (out.vertices * weights.to(dev)).sum() + out.joints.pow(2).sum();
      }
      loss.backward();
      grads[k] = {bt.grad().cpu(), pt.grad().cpu(), ot.grad().cpu()};
      ++k;
    }
    CHECK(max_abs(outs[0], outs[1]) < 1e-5);
    for (size_t i = 0; i < 3; ++i) {
      CAPTURE(i);
      CHECK(max_abs(grads[0][i], grads[1][i]) / scale(grads[0][i]) < 1e-5);
    }
  }
}
