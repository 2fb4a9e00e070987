#include "body/blend_gemm.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <algorithm>

#include "body/cpu_features.h"

namespace mshape::body {

namespace {

constexpr int64_t kPanel = 48;  // columns per panel: three 16-float vectors
constexpr int64_t kRows = 8;    // batch rows per register block: 8×3 accumulators

#if MSHAPE_HAVE_AVX512_KERNEL
// R rows of the batch against one panel: out[R, ≤48] = bias + a[R, K]·panel[K, 48]
// (a with row stride K, out with row stride ldo, masked columns beyond the
// matrix). R <= kRows, so the 3·R accumulators stay in zmm registers.
// Not inlined: inlined into the panel loop, GCC 12 kept the caller's bias
// vectors live across it and spilled the panel's three vectors to the stack
// on every k (47 instead of 75-90 GMAC/s at B = 32 on this machine).
template <int R>
__attribute__((target("avx512f"), noinline)) void panel_block(const float* a, int64_t k,
                                                              const float* panel,
                                                              const __m512 bias[3],
                                                              const __mmask16 mask[3], float* out,
                                                              int64_t ldo) {
  __m512 acc[R][3];
  for (int i = 0; i < R; ++i)
    for (int j = 0; j < 3; ++j) acc[i][j] = bias[j];
  for (int64_t kk = 0; kk < k; ++kk) {
    const float* w = panel + kk * kPanel;
    const __m512 w0 = _mm512_loadu_ps(w), w1 = _mm512_loadu_ps(w + 16),
                 w2 = _mm512_loadu_ps(w + 32);
#pragma GCC unroll 8
    for (int i = 0; i < R; ++i) {
      const __m512 av = _mm512_set1_ps(a[i * k + kk]);
      acc[i][0] = _mm512_fmadd_ps(av, w0, acc[i][0]);
      acc[i][1] = _mm512_fmadd_ps(av, w1, acc[i][1]);
      acc[i][2] = _mm512_fmadd_ps(av, w2, acc[i][2]);
    }
  }
  for (int i = 0; i < R; ++i) {
    // The next panel's part of this row (192 bytes on): every row of the
    // batch is its own store stream, 32 at B = 32, more than the hardware
    // prefetchers follow.
    const float* next = out + i * ldo + kPanel;
    for (int off = 0; off < 48; off += 16)
      _mm_prefetch(reinterpret_cast<const char*>(next + off), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(next + 47), _MM_HINT_T0);
    for (int j = 0; j < 3; ++j) _mm512_mask_storeu_ps(out + i * ldo + 16 * j, mask[j], acc[i][j]);
  }
}

template <int R>
__attribute__((target("avx512f"))) void rows_tail(int64_t rows, const float* a, int64_t k,
                                                  const float* panel, const __m512 bias[3],
                                                  const __mmask16 mask[3], float* out,
                                                  int64_t ldo) {
  if constexpr (R > 0) {
    if (rows == R) return panel_block<R>(a, k, panel, bias, mask, out, ldo);
    rows_tail<R - 1>(rows, a, k, panel, bias, mask, out, ldo);
  }
}

__attribute__((target("avx512f"))) void blend_panels(int64_t p0, int64_t p1, const float* tmpl,
                                                     const float* a, int64_t b, int64_t k,
                                                     const float* packed, int64_t n, float* out) {
  for (int64_t p = p0; p < p1; ++p) {
    const int64_t n0 = p * kPanel, width = std::min(kPanel, n - n0);
    __mmask16 mask[3];
    __m512 bias[3];
    for (int j = 0; j < 3; ++j) {
      const int64_t r = width - 16 * j;
      mask[j] = r >= 16 ? __mmask16(0xFFFF) : r <= 0 ? __mmask16(0) : __mmask16((1u << r) - 1);
      bias[j] = _mm512_maskz_loadu_ps(mask[j], tmpl + n0 + 16 * j);
    }
    const float* panel = packed + p * k * kPanel;
    int64_t r0 = 0;
    for (; r0 + kRows <= b; r0 += kRows)
      panel_block<kRows>(a + r0 * k, k, panel, bias, mask, out + r0 * n + n0, n);
    if (r0 < b)
      rows_tail<kRows - 1>(b - r0, a + r0 * k, k, panel, bias, mask, out + r0 * n + n0, n);
  }
}

void blend_forward_avx512(const float* tmpl, const float* a, int64_t b, int64_t k,
                          const float* packed, int64_t n, float* out) {
  const int64_t panels = (n + kPanel - 1) / kPanel;
  // Grain: a few panels per task; each panel is K·48 floats of the packed copy.
  at::parallel_for(0, panels, 8, [&](int64_t p0, int64_t p1) {
    blend_panels(p0, p1, tmpl, a, b, k, packed, n, out);
  });
}
#endif

// out = template + coeffs·dirsᵀ with the kernel; grad_coeffs = grad·dirs.
struct BlendFunction : public torch::autograd::Function<BlendFunction> {
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& coeffs,
                            const at::Tensor& template_flat, const at::Tensor& dirs,
                            const at::Tensor& packed) {
    ctx->saved_data["dirs"] = dirs;
    const auto a = coeffs.contiguous();
    const int64_t b = a.size(0), k = a.size(1), n = dirs.size(0);
    auto out = torch::empty({b, n}, a.options());
#if MSHAPE_HAVE_AVX512_KERNEL
    const auto t = template_flat.contiguous();
    blend_forward_avx512(t.data_ptr<float>(), a.data_ptr<float>(), b, k, packed.data_ptr<float>(),
                         n, out.data_ptr<float>());
#else
    (void)packed;
    TORCH_INTERNAL_ASSERT(false, "blend kernel called without AVX-512 support");
#endif
    return out;
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto dirs = ctx->saved_data["dirs"].toTensor();
    return {grads[0].mm(dirs), at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

at::Tensor pack_blend_dirs(const at::Tensor& dirs) {
#if MSHAPE_HAVE_AVX512_KERNEL
  if (!cpu_has_avx512f() || !dirs.defined() || dirs.dim() != 2 || !dirs.is_cpu() ||
      dirs.scalar_type() != at::kFloat)
    return {};
  torch::NoGradGuard no_grad;
  const int64_t n = dirs.size(0), k = dirs.size(1);
  const int64_t panels = (n + kPanel - 1) / kPanel;
  // [N,K] -> zero-padded [panels·48, K] -> [panels, K, 48].
  auto padded = torch::zeros({panels * kPanel, k}, dirs.options());
  padded.narrow(0, 0, n).copy_(dirs);
  return padded.view({panels, kPanel, k}).transpose(1, 2).contiguous();
#else
  (void)dirs;
  return {};
#endif
}

at::Tensor blend_shapes(const at::Tensor& template_flat, const at::Tensor& coeffs,
                        const at::Tensor& dirs, const at::Tensor& packed) {
  TORCH_CHECK(coeffs.dim() == 2 && dirs.dim() == 2 && coeffs.size(1) == dirs.size(1) &&
                  template_flat.numel() == dirs.size(0),
              "blend_shapes: coeffs [B,K], dirs [N,K], template [N] expected, got ", coeffs.sizes(),
              ", ", dirs.sizes(), ", ", template_flat.sizes());
  const bool kernel = packed.defined() && coeffs.is_cpu() && coeffs.scalar_type() == at::kFloat &&
                      dirs.scalar_type() == at::kFloat && coeffs.size(0) > 0;
  if (!kernel) return torch::addmm(template_flat.view({1, -1}), coeffs, dirs.t());
  return BlendFunction::apply(coeffs, template_flat, dirs, packed);
}

}  // namespace mshape::body
