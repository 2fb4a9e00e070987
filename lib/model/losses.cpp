#include "model/losses.h"

#include "core/torch_api.h"

#include <cmath>

#include "core/error.h"

namespace mshape::model {

void LossOptions::check() const {
  MSHAPE_CHECK(lambda_glob >= 0, "lambda_glob must be >= 0, got ", lambda_glob);
  MSHAPE_CHECK(lambda_2d >= 0, "lambda_2d must be >= 0, got ", lambda_2d);
  MSHAPE_CHECK(lambda_shape > 0, "lambda_shape must be > 0, got ", lambda_shape);
  MSHAPE_CHECK(lambda_vertex >= 0, "lambda_vertex must be >= 0, got ", lambda_vertex);
  MSHAPE_CHECK(lambda_joints3d >= 0, "lambda_joints3d must be >= 0, got ", lambda_joints3d);
  MSHAPE_CHECK(num_samples >= 1, "num_samples must be >= 1, got ", num_samples);
}

torch::Tensor gaussian_nll(const torch::Tensor& mean, const torch::Tensor& log_var,
                           const torch::Tensor& target) {
  TORCH_CHECK(mean.dim() == 2 && mean.sizes() == log_var.sizes() && mean.sizes() == target.sizes(),
              "gaussian_nll: mean, log_var and target must be equal [B,D], got ", mean.sizes(),
              ", ", log_var.sizes(), ", ", target.sizes());
  // Eqn. 5 with log σ² predicted directly: log(2πσ²) = log 2π + log σ², and
  // (x−μ)²/σ² = (x−μ)² exp(−log σ²), which stays finite for large log σ².
  const double log_2pi = std::log(2.0 * M_PI);
  return (log_var + log_2pi + (target - mean).pow(2) * torch::exp(-log_var)).sum(1);
}

torch::Tensor rotation_frobenius_loss(const torch::Tensor& rotmat_pred,
                                      const torch::Tensor& rotmat_target) {
  TORCH_CHECK(rotmat_pred.dim() == 3 && rotmat_pred.size(1) == 3 && rotmat_pred.size(2) == 3 &&
                  rotmat_pred.sizes() == rotmat_target.sizes(),
              "rotation_frobenius_loss: expected two [B,3,3], got ", rotmat_pred.sizes(), " and ",
              rotmat_target.sizes());
  return (rotmat_target - rotmat_pred).pow(2).sum({1, 2});
}

torch::Tensor sample_gaussian(const torch::Tensor& mean, const torch::Tensor& log_var,
                              int num_samples, c10::optional<at::Generator> generator) {
  TORCH_CHECK(mean.dim() == 2 && mean.sizes() == log_var.sizes(),
              "sample_gaussian: mean and log_var must be equal [B,D], got ", mean.sizes(), " and ",
              log_var.sizes());
  TORCH_CHECK(num_samples >= 1, "sample_gaussian: num_samples must be >= 1");
  const auto b = mean.size(0), d = mean.size(1);
  // A CPU generator drives the noise on any device (drawn on the CPU, then
  // moved), so a seeded run gives the same samples on CPU and CUDA.
  const bool same_device = !generator.has_value() || generator->device().is_cpu() == mean.is_cpu();
  auto eps = same_device ? at::normal(0.0, 1.0, {b, num_samples, d}, generator, mean.options())
                         : at::normal(0.0, 1.0, {b, num_samples, d}, generator,
                                      mean.options().device(torch::kCPU))
                               .to(mean.device());
  return mean.unsqueeze(1) + torch::exp(0.5 * log_var).unsqueeze(1) * eps;
}

torch::Tensor reprojection_loss(const torch::Tensor& joints2d_pred,
                                const torch::Tensor& joints2d_target,
                                const torch::Tensor& visibility) {
  TORCH_CHECK(joints2d_pred.dim() == 4 && joints2d_pred.size(3) == 2,
              "reprojection_loss: prediction must be [B,S,J,2], got ", joints2d_pred.sizes());
  const auto b = joints2d_pred.size(0), j = joints2d_pred.size(2);
  TORCH_CHECK(joints2d_target.sizes() == torch::IntArrayRef({b, j, 2}),
              "reprojection_loss: target must be [B,J,2] = [", b, ",", j, ",2], got ",
              joints2d_target.sizes());
  TORCH_CHECK(visibility.sizes() == torch::IntArrayRef({b, j}),
              "reprojection_loss: visibility must be [B,J], got ", visibility.sizes());
  const auto sq = (joints2d_pred - joints2d_target.unsqueeze(1)).pow(2).sum(-1);  // [B,S,J]
  return (sq * visibility.to(sq.scalar_type()).unsqueeze(1)).sum(-1).mean(1);
}

}  // namespace mshape::model
