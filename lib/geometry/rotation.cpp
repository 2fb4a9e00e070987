#include "geometry/rotation.h"

#include "core/torch_api.h"

namespace mshape::geometry {

namespace {

void check_last_dims(const at::Tensor& t, std::initializer_list<int64_t> dims, const char* fn,
                     const char* arg) {
  const int64_t n = static_cast<int64_t>(dims.size());
  bool ok = t.dim() >= n;
  int64_t i = 0;
  for (int64_t d : dims) {
    if (ok && t.size(t.dim() - n + i) != d) ok = false;
    ++i;
  }
  TORCH_CHECK(ok, fn, ": argument '", arg, "' must have trailing shape ", at::IntArrayRef(dims),
              ", got ", t.sizes());
  TORCH_CHECK(t.is_floating_point(), fn, ": argument '", arg, "' must be floating point, got ",
              t.scalar_type());
}

// Skew-symmetric matrices [...,3,3] of vectors [...,3].
at::Tensor skew(const at::Tensor& v) {
  auto x = v.select(-1, 0), y = v.select(-1, 1), z = v.select(-1, 2);
  auto o = torch::zeros_like(x);
  return torch::stack({o, -z, y, z, o, -x, -y, x, o}, -1).unflatten(-1, {3, 3});
}

}  // namespace

at::Tensor axis_angle_to_matrix(const at::Tensor& axis_angle) {
  check_last_dims(axis_angle, {3}, "axis_angle_to_matrix", "axis_angle");
  auto a2 = (axis_angle * axis_angle).sum(-1, true);  // [...,1] angle²
  auto small = a2 < 1e-6;                             // angle < 1e-3
  // Taylor branch: sin a/a = 1 − a²/6 + a⁴/120, (1 − cos a)/a² = 1/2 − a²/24 + a⁴/720
  // (truncation < 1e-21). Otherwise the closed forms, with 1 − cos a written
  // as 2 sin²(a/2) to avoid cancellation. The unused branch sees a safe angle.
  auto a2_t = torch::where(small, a2, torch::zeros_like(a2));
  auto s_t = 1 - a2_t / 6 + a2_t * a2_t / 120;
  auto c_t = 0.5 - a2_t / 24 + a2_t * a2_t / 720;
  auto a = torch::where(small, torch::ones_like(a2), a2).sqrt();
  auto half = (a * 0.5).sin();
  auto s_g = a.sin() / a;
  auto c_g = 2 * half * half / (a * a);
  auto s = torch::where(small, s_t, s_g).unsqueeze(-1);
  auto c = torch::where(small, c_t, c_g).unsqueeze(-1);
  auto eye = torch::eye(3, axis_angle.options());
  // K² = θθᵀ − |θ|² I.
  auto k2 = axis_angle.unsqueeze(-1) * axis_angle.unsqueeze(-2) - a2.unsqueeze(-1) * eye;
  return eye + s * skew(axis_angle) + c * k2;
}

at::Tensor axis_angle_to_matrix_smplx(const at::Tensor& axis_angle) {
  check_last_dims(axis_angle, {3}, "axis_angle_to_matrix_smplx", "axis_angle");
  // smplx batch_rodrigues: the 1e-8 offset keeps the norm away from 0 so the
  // direction (and its gradient) stay finite at θ = 0, where R = I exactly.
  auto angle = (axis_angle + 1e-8).norm(2, -1, /*keepdim=*/true);  // [...,1]
  auto dir = axis_angle / angle;
  auto s = angle.sin().unsqueeze(-1);
  auto c1 = (1 - angle.cos()).unsqueeze(-1);
  auto k = skew(dir);
  // K² = d dᵀ − (d·d) I holds for any d, and is cheaper than a batched matmul.
  auto eye = torch::eye(3, axis_angle.options());
  auto k2 = dir.unsqueeze(-1) * dir.unsqueeze(-2) - (dir * dir).sum(-1, true).unsqueeze(-1) * eye;
  return eye + s * k + c1 * k2;
}

at::Tensor matrix_to_axis_angle(const at::Tensor& rotation) {
  check_last_dims(rotation, {3, 3}, "matrix_to_axis_angle", "rotation");
  const auto& r = rotation;
  auto at = [&](int i, int j) { return r.select(-2, i).select(-1, j); };
  auto trace = at(0, 0) + at(1, 1) + at(2, 2);
  auto c = ((trace - 1) * 0.5).clamp(-1, 1);  // cos θ
  // Antisymmetric part: (R − Rᵀ)/2 = sin θ [n]×, so sv = sin θ · n.
  auto sv = torch::stack({at(2, 1) - at(1, 2), at(0, 2) - at(2, 0), at(1, 0) - at(0, 1)}, -1) * 0.5;
  auto s2 = (sv * sv).sum(-1);  // sin² θ

  // Three regimes, all evaluated (batched) and selected with where(); the
  // inputs of each branch are sanitised where unused so neither values nor
  // gradients of the unused branches can produce NaN.
  auto positive = c > 0;                        // θ < π/2
  auto tiny = positive.logical_and(s2 < 1e-6);  // θ < 1e-3
  auto general = positive.logical_and(tiny.logical_not());
  auto one = torch::ones_like(s2);

  // (1) θ small: θ/sin θ = asin(s)/s = 1 + s²/6 + 3s⁴/40 + O(s⁶); error < 1e-18.
  auto s2_t = torch::where(tiny, s2, torch::zeros_like(s2));
  auto f_tiny = 1 + s2_t / 6 + s2_t * s2_t * (3.0 / 40.0);

  // (2) 1e-3 ≤ θ < π/2: θ = atan2(sin, cos), axis = sv / sin.
  auto s_g = torch::where(general, s2, one).sqrt();
  auto c_g = torch::where(general, c, one);
  auto f_general = torch::atan2(s_g, c_g) / s_g;

  auto aa_small = sv * torch::where(tiny, f_tiny, f_general).unsqueeze(-1);

  // (3) θ ≥ π/2: the axis from the symmetric part, which is well conditioned
  // there (1 − cos θ ≥ 1): (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)·n nᵀ. Take the
  // column with the largest diagonal entry (≥ 1/3), normalise, and orient it
  // along sv (sin θ ≥ 0). θ itself from atan2 is accurate everywhere.
  auto large = positive.logical_not();
  auto c_l = torch::where(large, c, -one);
  auto s_l = torch::where(large, s2, torch::zeros_like(s2)).clamp_min(0);
  auto eye = torch::eye(3, r.options());
  auto nn = ((r + r.transpose(-1, -2)) * 0.5 - c_l.unsqueeze(-1).unsqueeze(-1) * eye) /
            (1 - c_l).unsqueeze(-1).unsqueeze(-1);
  auto diag = nn.diagonal(0, -2, -1);                        // [...,3]
  auto k = diag.argmax(-1, /*keepdim=*/true);                // [...,1]
  auto idx = k.unsqueeze(-2).expand_as(diag.unsqueeze(-1));  // [...,3,1]
  auto col = nn.gather(-1, idx).squeeze(-1);                 // [...,3] = column k
  auto nkk = diag.gather(-1, k).clamp_min(1e-12);            // [...,1]
  auto n = col / nkk.sqrt();
  auto sign =
      torch::where((n * sv).sum(-1, true) < 0, -torch::ones_like(nkk), torch::ones_like(nkk));
  // sqrt(s²) would have an infinite gradient at exactly π; atan2(sin, cos)
  // with sin = sqrt(s²) is only evaluated with s² > 0 or gradient-free at 0.
  auto theta_l =
      torch::atan2(torch::where(s_l > 0, s_l, one).sqrt() * (s_l > 0).to(s_l.dtype()), c_l);
  auto aa_large = n * sign * theta_l.unsqueeze(-1);

  return torch::where(large.unsqueeze(-1), aa_large, aa_small);
}

at::Tensor rot6d_to_matrix(const at::Tensor& rot6d) {
  check_last_dims(rot6d, {6}, "rot6d_to_matrix", "rot6d");
  auto m = rot6d.unflatten(-1, {3, 2});
  auto a1 = m.select(-1, 0), a2 = m.select(-1, 1);
  auto normalise = [](const at::Tensor& v) { return v / v.norm(2, -1, true).clamp_min(1e-12); };
  auto b1 = normalise(a1);
  auto b2 = normalise(a2 - (b1 * a2).sum(-1, true) * b1);
  auto b3 = torch::linalg_cross(b1, b2, -1);
  return torch::stack({b1, b2, b3}, -1);
}

at::Tensor matrix_to_rot6d(const at::Tensor& rotation) {
  check_last_dims(rotation, {3, 3}, "matrix_to_rot6d", "rotation");
  return rotation.narrow(-1, 0, 2).flatten(-2);
}

at::Tensor rotation_mean(const at::Tensor& rotations) {
  TORCH_CHECK(rotations.dim() == 4 && rotations.size(1) >= 1 && rotations.size(2) == 3 &&
                  rotations.size(3) == 3,
              "rotation_mean: rotations must be [B,K,3,3] with K >= 1, got ", rotations.sizes());
  // argmin_R Σ‖R − R_k‖²_F = argmax_R tr(Rᵀ M̄): the orthogonal Procrustes
  // solution, with the sign of the last singular direction fixed so det = +1.
  const auto mean = rotations.mean(1);
  auto [u, s, vh] = torch::linalg_svd(mean, /*full_matrices=*/false);
  const auto det = torch::det(u.matmul(vh));
  auto fix = torch::ones_like(s);
  fix.select(-1, 2).copy_(det);
  return (u * fix.unsqueeze(-2)).matmul(vh);
}

}  // namespace mshape::geometry
