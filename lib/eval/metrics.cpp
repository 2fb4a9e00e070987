#include "eval/metrics.h"

#include "core/torch_api.h"

namespace mshape::eval {

namespace {
void check_pair(const char* fn, const torch::Tensor& pred, const torch::Tensor& target) {
  TORCH_CHECK(pred.dim() == 3 && pred.size(2) == 3 && pred.sizes() == target.sizes(), fn,
              ": expected two equal [B,N,3] point sets, got ", pred.sizes(), " and ",
              target.sizes());
}
}  // namespace

torch::Tensor scale_correct(const torch::Tensor& pred, const torch::Tensor& target) {
  check_pair("scale_correct", pred, target);
  const auto pc = pred - pred.mean(1, true);
  const auto tm = target.mean(1, true);
  const auto rms = [](const torch::Tensor& x) { return x.pow(2).sum(2).mean(1, true).sqrt(); };
  const auto scale = rms(target - tm) / rms(pc).clamp_min(1e-12);  // [B,1]
  return pc * scale.unsqueeze(2) + tm;
}

torch::Tensor procrustes_align(const torch::Tensor& pred, const torch::Tensor& target) {
  check_pair("procrustes_align", pred, target);
  // Umeyama (1991) in float64 for a stable SVD.
  const auto x = pred.to(torch::kFloat64), y = target.to(torch::kFloat64);
  const auto mx = x.mean(1, true), my = y.mean(1, true);
  const auto xc = x - mx, yc = y - my;
  const auto cov = torch::matmul(yc.transpose(1, 2), xc);  // [B,3,3] Σ y xᵀ
  auto [u, s, vh] = torch::linalg_svd(cov, /*full_matrices=*/false);
  // Reflection fix: flip the last singular direction when det(U Vᵀ) < 0.
  const auto d = torch::sign(torch::det(torch::matmul(u, vh)));
  auto corr = torch::ones_like(s);
  corr.select(1, 2).copy_(d);
  const auto rot = torch::matmul(u * corr.unsqueeze(1), vh);  // [B,3,3]
  const auto var_x = xc.pow(2).sum({1, 2});
  const auto scale = (s * corr).sum(1) / var_x.clamp_min(1e-24);  // [B]
  const auto aligned = scale.view({-1, 1, 1}) * torch::matmul(xc, rot.transpose(1, 2)) + my;
  return aligned.to(pred.scalar_type());
}

torch::Tensor mean_point_error(const torch::Tensor& pred, const torch::Tensor& target) {
  check_pair("mean_point_error", pred, target);
  return (pred - target).norm(2, 2).mean(1);
}

torch::Tensor error_sc(const torch::Tensor& pred, const torch::Tensor& target) {
  return mean_point_error(scale_correct(pred, target), target);
}

torch::Tensor error_pa(const torch::Tensor& pred, const torch::Tensor& target) {
  return mean_point_error(procrustes_align(pred, target), target);
}

torch::Tensor rotation_geodesic_error(const torch::Tensor& pred, const torch::Tensor& target) {
  TORCH_CHECK(
      pred.dim() >= 2 && pred.size(-1) == 3 && pred.size(-2) == 3 && pred.sizes() == target.sizes(),
      "rotation_geodesic_error: expected two equal [...,3,3] rotations, got ", pred.sizes(),
      " and ", target.sizes());
  TORCH_CHECK(pred.is_floating_point() && pred.scalar_type() == target.scalar_type(),
              "rotation_geodesic_error: expected float32/float64 of one dtype");
  const auto m = torch::matmul(pred.transpose(-1, -2), target);
  // sin from the antisymmetric part, cos from the trace: atan2 keeps full
  // precision over the whole range (acos loses it near 0 and π).
  const auto w = torch::stack({m.select(-1, 1).select(-1, 2) - m.select(-1, 2).select(-1, 1),
                               m.select(-1, 2).select(-1, 0) - m.select(-1, 0).select(-1, 2),
                               m.select(-1, 0).select(-1, 1) - m.select(-1, 1).select(-1, 0)},
                              -1);
  const auto s = 0.5 * w.norm(2, -1);
  const auto c = 0.5 * (m.diagonal(0, -2, -1).sum(-1) - 1.0);
  return torch::atan2(s, c);
}

}  // namespace mshape::eval
