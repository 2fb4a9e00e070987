#include <thread>
#include <vector>

#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include "model/head.h"

namespace m = mshape::model;

TEST_CASE("distribution network output shapes and initial state", "[model][network]") {
  torch::manual_seed(0);
  m::NetworkOptions opt;
  opt.encoder.width = 16;  // small and fast for the test
  m::DistributionNetwork net(opt);
  net->eval();
  auto proxy = torch::rand({2, 18, 64, 64});
  auto p = net->forward(proxy);
  CHECK(p.pose_mean.sizes() == torch::IntArrayRef({2, 69}));
  CHECK(p.pose_log_var.sizes() == torch::IntArrayRef({2, 69}));
  CHECK(p.shape_mean.sizes() == torch::IntArrayRef({2, 10}));
  CHECK(p.shape_log_var.sizes() == torch::IntArrayRef({2, 10}));
  CHECK(p.global_rotmat.sizes() == torch::IntArrayRef({2, 3, 3}));
  CHECK(p.cam.sizes() == torch::IntArrayRef({2, 3}));
  CHECK(opt.head.output_dim() == 164);
  // Initial camera scale near init_scale, variances near 1.
  CHECK(p.cam.select(1, 0).sub(0.9).abs().max().item<float>() < 0.1);
  CHECK(p.pose_var().sub(1).abs().max().item<float>() < 0.5);
  // Rotation is orthonormal.
  auto rtr = torch::matmul(p.global_rotmat.transpose(1, 2), p.global_rotmat);
  CHECK(torch::allclose(rtr, torch::eye(3).expand({2, 3, 3}), 1e-4, 1e-5));
}

TEST_CASE("6D rotation head starts at a valid rotation", "[model][network]") {
  m::NetworkOptions opt;
  opt.encoder.width = 8;
  opt.head.rotation = m::Rotation::k6d;
  CHECK(opt.head.output_dim() == 167);
  m::DistributionNetwork net(opt);
  net->eval();
  auto p = net->forward(torch::rand({1, 18, 32, 32}));
  CHECK(p.global_raw.size(1) == 6);
  CHECK(torch::det(p.global_rotmat).sub(1).abs().max().item<float>() < 1e-4);
}

TEST_CASE("invalid network options are rejected", "[model][network]") {
  m::HeadOptions h;
  CHECK_THROWS_WITH(mshape::parse_enum<m::Rotation>("quaternion", "head.rotation"),
                    "head.rotation: expected one of axis_angle, 6d; got 'quaternion'");
  m::EncoderOptions e;
  e.width = 3;
  CHECK_THROWS_WITH(e.check(), Catch::Contains("width must be a positive multiple of 4"));
}

TEST_CASE("first forward from two threads at once matches a serial forward", "[model][network]") {
  // The encoder converts its weights to channels-last on the first CPU
  // forward; two threads doing so together must neither race nor differ.
  torch::manual_seed(0);
  m::NetworkOptions opt;
  opt.encoder.width = 16;
  m::DistributionNetwork serial(opt);
  torch::manual_seed(0);
  m::DistributionNetwork shared(opt);  // the same initial weights as serial
  serial->eval();
  shared->eval();
  torch::NoGradGuard no_grad;
  const auto proxy = torch::rand({2, 18, 64, 64});
  const auto expected = serial->forward(proxy).shape_mean;
  torch::Tensor out[2];
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t)
    threads.emplace_back([&, t] { out[t] = shared->forward(proxy).shape_mean; });
  for (auto& th : threads) th.join();
  for (int t = 0; t < 2; ++t) CHECK(torch::allclose(out[t], expected, 1e-5, 1e-6));
}
