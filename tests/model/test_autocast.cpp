// Mixed precision (model/autocast.h, runtime.autocast): on the CPU, where
// LibTorch 1.13 has bf16 autocast, the encoder's features in bf16 and the
// head's outputs in float32, close to the float32 network's, and gradients
// that reach every parameter.

#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include "core/error.h"
#include "model/autocast.h"
#include "model/head.h"

namespace m = mshape::model;

TEST_CASE("AutocastScope enables bf16 autocast and restores the previous state", "[model]") {
  auto x = torch::randn({4, 8}), w = torch::randn({8, 3});
  CHECK(torch::mm(x, w).scalar_type() == torch::kFloat32);
  {
    m::AutocastScope outer(c10::DeviceType::CPU, torch::kBFloat16);
    CHECK(torch::mm(x, w).scalar_type() == torch::kBFloat16);
    {
      m::AutocastScope inner(c10::DeviceType::CPU, torch::kBFloat16);
      CHECK(torch::mm(x, w).scalar_type() == torch::kBFloat16);
    }
    CHECK(torch::mm(x, w).scalar_type() == torch::kBFloat16);
  }
  CHECK(torch::mm(x, w).scalar_type() == torch::kFloat32);
}

TEST_CASE("the network with autocast bf16: float32 outputs close to float32, gradients flow",
          "[model]") {
  m::NetworkOptions o;
  o.encoder.width = 8;
  torch::manual_seed(4);
  m::DistributionNetwork net(o);
  // Eval mode for the comparison: BatchNorm over a batch of 2 at 1x1 (layer4)
  // would divide near-equal values by their near-zero spread and amplify any
  // rounding difference.
  net->eval();
  torch::manual_seed(9);
  const auto proxy = torch::rand({2, 18, 32, 32});
  const auto ref = net->forward(proxy);
  net->set_autocast(mshape::Autocast::kBf16);
  CHECK(net->autocast());
  auto mixed = net->forward(proxy);
  CHECK(mixed.shape_mean.scalar_type() == torch::kFloat32);
  CHECK(mixed.pose_log_var.scalar_type() == torch::kFloat32);
  CHECK(mixed.global_rotmat.scalar_type() == torch::kFloat32);
  CHECK(torch::isfinite(mixed.pose_mean).all().item<bool>());
  // bf16 keeps ~3 significant digits; ~20 layers of it stay within a few %.
  const double rel = (mixed.pose_mean - ref.pose_mean).norm().item<double>() /
                     ref.pose_mean.norm().item<double>();
  CHECK(rel < 5e-2);
  net->train();
  net->zero_grad();
  mixed = net->forward(proxy);
  (mixed.pose_mean.sum() + mixed.shape_mean.sum()).backward();
  for (const auto& p : net->named_parameters()) {
    CAPTURE(p.key());
    REQUIRE(p.value().grad().defined());
    CHECK(p.value().grad().scalar_type() == torch::kFloat32);
  }
  net->set_autocast(mshape::Autocast::kOff);
  CHECK_FALSE(net->autocast());
  CHECK_THROWS_AS(mshape::parse_enum<mshape::Autocast>("fp8", "runtime.autocast"), mshape::Error);
}
