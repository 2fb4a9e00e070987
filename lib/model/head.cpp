#include "model/head.h"

#include "core/torch_api.h"

#include "core/error.h"
#include "geometry/rotation.h"
#include "model/autocast.h"

namespace mshape::model {

namespace nn = torch::nn;

void HeadOptions::check() const {
  MSHAPE_CHECK(hidden > 0, "hidden must be positive, got ", hidden);
  MSHAPE_CHECK(num_pose > 0 && num_pose % 3 == 0,
               "num_pose must be a positive multiple of 3, got ", num_pose);
  MSHAPE_CHECK(num_betas > 0, "num_betas must be positive, got ", num_betas);
  MSHAPE_CHECK(init_scale > 0, "init_scale must be positive, got ", init_scale);
}

torch::Tensor Prediction::pose_var() const { return torch::exp(pose_log_var); }
torch::Tensor Prediction::shape_var() const { return torch::exp(shape_log_var); }
torch::Tensor Prediction::global_orient() const {
  return geometry::matrix_to_axis_angle(global_rotmat);
}

DistributionHeadImpl::DistributionHeadImpl(int feature_dim, const HeadOptions& options)
    : options_(options) {
  options_.check();
  fc1_ = register_module("fc1", nn::Linear(feature_dim, options_.hidden));
  fc2_ = register_module("fc2", nn::Linear(options_.hidden, options_.output_dim()));
  // Start near the prior: small outputs, so μ ≈ 0 (mean pose/shape), log σ² ≈ 0
  // and the camera scale at init_scale (added in forward()).
  {
    torch::NoGradGuard no_grad;
    fc2_->weight.mul_(0.01);
    fc2_->bias.zero_();
  }
}

namespace {
// The 6D output is biased towards the identity so the initial rotation is valid.
torch::Tensor identity6(const torch::TensorOptions& o) {
  return torch::tensor({1.0, 0.0, 0.0, 1.0, 0.0, 0.0}, o).unsqueeze(0);
}
}  // namespace

torch::Tensor global_raw_from_rotmat(const torch::Tensor& rotmat, int64_t rotation_dim) {
  TORCH_CHECK(rotation_dim == 3 || rotation_dim == 6, "rotation_dim must be 3 or 6, got ",
              rotation_dim);
  if (rotation_dim == 3) return geometry::matrix_to_axis_angle(rotmat);
  return geometry::matrix_to_rot6d(rotmat) - identity6(rotmat.options());
}

Prediction DistributionHeadImpl::forward(const torch::Tensor& features) {
  TORCH_CHECK(features.dim() == 2, "head input must be [B,F], got ", features.sizes());
  // Sec. 4: one hidden layer of 512 units with ELU, then a linear output layer.
  const auto y = fc2_(torch::elu(fc1_(features)));
  const int64_t np = options_.num_pose, nb = options_.num_betas, nr = options_.rotation_dim();
  auto parts = y.split_with_sizes({np, np, nb, nb, nr, 3}, 1);
  Prediction p;
  p.pose_mean = parts[0];
  p.pose_log_var = parts[1];
  p.shape_mean = parts[2];
  p.shape_log_var = parts[3];
  p.global_raw = parts[4];
  if (nr == 6) {
    p.global_rotmat = geometry::rot6d_to_matrix(p.global_raw + identity6(y.options()));
  } else {
    p.global_rotmat = geometry::axis_angle_to_matrix(p.global_raw);
  }
  const auto scale_offset = torch::tensor({options_.init_scale, 0.0, 0.0}, y.options());
  p.cam = parts[5] + scale_offset;
  return p;
}

DistributionNetworkImpl::DistributionNetworkImpl(const NetworkOptions& options)
    : options_(options) {
  options_.check();
  encoder_ = register_module("encoder", ResNet18Encoder(options_.encoder));
  head_ = register_module("head", DistributionHead(options_.encoder.feature_dim(), options_.head));
}

void DistributionNetworkImpl::set_autocast(Autocast mode) { autocast_ = mode == Autocast::kBf16; }

Prediction DistributionNetworkImpl::forward(const torch::Tensor& proxy) {
  if (!autocast_) return head_->forward(encoder_->forward(proxy));
  torch::Tensor features;
  {
    AutocastScope scope(proxy.device().type(), torch::kBFloat16);
    features = encoder_->forward(proxy);
  }
  return head_->forward(features.to(torch::kFloat32));
}

}  // namespace mshape::model
