#include "body/blend_gemm.h"

#include <ATen/Parallel.h>
#include "core/torch_api.h"
#include <torch/autograd.h>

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
// --- AVX2 + FMA (CPUs without AVX-512F) -------------------------------------
// Forward: panels of 16 columns (two ymm), 6 batch rows per register block
// (12 accumulators + 2 panel vectors + 1 broadcast of the 16 ymm registers).
constexpr int64_t kPanel8 = 16;
constexpr int64_t kRows8 = 6;

template <int R>
__attribute__((target("avx2,fma"), noinline)) void panel_block8(const float* a, int64_t k,
                                                                const float* panel,
                                                                const float* bias, int64_t width,
                                                                float* out, int64_t ldo) {
  __m256 acc[R][2];
  alignas(32) float tmp[kPanel8];
  const bool full = width == kPanel8;
  if (full) {
    acc[0][0] = _mm256_loadu_ps(bias);
    acc[0][1] = _mm256_loadu_ps(bias + 8);
  } else {
    for (int64_t c = 0; c < kPanel8; ++c) tmp[c] = c < width ? bias[c] : 0.0f;
    acc[0][0] = _mm256_load_ps(tmp);
    acc[0][1] = _mm256_load_ps(tmp + 8);
  }
  for (int i = 1; i < R; ++i) {
    acc[i][0] = acc[0][0];
    acc[i][1] = acc[0][1];
  }
  for (int64_t kk = 0; kk < k; ++kk) {
    const __m256 w0 = _mm256_loadu_ps(panel + kk * kPanel8),
                 w1 = _mm256_loadu_ps(panel + kk * kPanel8 + 8);
#pragma GCC unroll 6
    for (int i = 0; i < R; ++i) {
      const __m256 av = _mm256_broadcast_ss(a + i * k + kk);
      acc[i][0] = _mm256_fmadd_ps(av, w0, acc[i][0]);
      acc[i][1] = _mm256_fmadd_ps(av, w1, acc[i][1]);
    }
  }
  for (int i = 0; i < R; ++i) {
    float* o = out + i * ldo;
    _mm_prefetch(reinterpret_cast<const char*>(o + kPanel8), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(o + 2 * kPanel8 - 1), _MM_HINT_T0);
    if (full) {
      _mm256_storeu_ps(o, acc[i][0]);
      _mm256_storeu_ps(o + 8, acc[i][1]);
    } else {
      _mm256_store_ps(tmp, acc[i][0]);
      _mm256_store_ps(tmp + 8, acc[i][1]);
      for (int64_t c = 0; c < width; ++c) o[c] = tmp[c];
    }
  }
}

// The full block (6 rows × 16 columns), the bulk of the work, with named
// accumulators: in the array form above GCC 12 stores every accumulator to
// the stack on each k (seen in perf annotate; slower than OpenBLAS then).
#define MSHAPE_ROW(i, c0, c1)                                    \
  {                                                              \
    const __m256 av = _mm256_broadcast_ss(a + (i) * k + kk);     \
    c0 = _mm256_fmadd_ps(av, w0, c0);                            \
    c1 = _mm256_fmadd_ps(av, w1, c1);                            \
  }
__attribute__((target("avx2,fma"), noinline)) void panel_full6(const float* a, int64_t k,
                                                               const float* panel,
                                                               const float* bias, float* out,
                                                               int64_t ldo) {
  const __m256 b0 = _mm256_loadu_ps(bias), b1 = _mm256_loadu_ps(bias + 8);
  __m256 c00 = b0, c01 = b1, c10 = b0, c11 = b1, c20 = b0, c21 = b1, c30 = b0, c31 = b1,
         c40 = b0, c41 = b1, c50 = b0, c51 = b1;
  for (int64_t kk = 0; kk < k; ++kk) {
    const __m256 w0 = _mm256_loadu_ps(panel + kk * kPanel8),
                 w1 = _mm256_loadu_ps(panel + kk * kPanel8 + 8);
    MSHAPE_ROW(0, c00, c01)
    MSHAPE_ROW(1, c10, c11)
    MSHAPE_ROW(2, c20, c21)
    MSHAPE_ROW(3, c30, c31)
    MSHAPE_ROW(4, c40, c41)
    MSHAPE_ROW(5, c50, c51)
  }
  const __m256 acc[6][2] = {{c00, c01}, {c10, c11}, {c20, c21},
                            {c30, c31}, {c40, c41}, {c50, c51}};
  for (int i = 0; i < 6; ++i) {
    float* o = out + i * ldo;
    _mm_prefetch(reinterpret_cast<const char*>(o + kPanel8), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(o + 2 * kPanel8 - 1), _MM_HINT_T0);
    _mm256_storeu_ps(o, acc[i][0]);
    _mm256_storeu_ps(o + 8, acc[i][1]);
  }
}
#undef MSHAPE_ROW

template <int R>
void rows_tail8(int64_t rows, const float* a, int64_t k, const float* panel, const float* bias,
                int64_t width, float* out, int64_t ldo) {
  if constexpr (R > 0) {
    if (rows == R) return panel_block8<R>(a, k, panel, bias, width, out, ldo);
    rows_tail8<R - 1>(rows, a, k, panel, bias, width, out, ldo);
  }
}

void blend_forward_avx2(const float* tmpl, const float* a, int64_t b, int64_t k,
                        const float* packed, int64_t n, float* out) {
  const int64_t panels = (n + kPanel8 - 1) / kPanel8;
  at::parallel_for(0, panels, 16, [&](int64_t p0, int64_t p1) {
    for (int64_t p = p0; p < p1; ++p) {
      const int64_t n0 = p * kPanel8, width = std::min(kPanel8, n - n0);
      const float* panel = packed + p * k * kPanel8;
      int64_t r0 = 0;
      for (; r0 + kRows8 <= b; r0 += kRows8) {
        if (width == kPanel8)
          panel_full6(a + r0 * k, k, panel, tmpl + n0, out + r0 * n + n0, n);
        else
          panel_block8<kRows8>(a + r0 * k, k, panel, tmpl + n0, width, out + r0 * n + n0, n);
      }
      if (r0 < b)
        rows_tail8<kRows8 - 1>(b - r0, a + r0 * k, k, panel, tmpl + n0, width,
                               out + r0 * n + n0, n);
    }
  });
}

// Backward: gc[B,K] = g[B,N]·dirs[N,K] on the row-major directions,
// vectorised along K: R <= 4 rows × Q <= 3 ymm (24 columns) of accumulators.
// The reduction over N runs in chunks of kChunk rows; within a chunk each
// 24-column slice of dirs (kChunk·2 cache lines, ~16 KB) stays in L1 while
// every row block of the batch passes over it. Only a partial last slice
// uses masked loads (vmaskmovps is slower than plain loads here).
constexpr int64_t kChunk = 128;
constexpr int64_t kCols = 24;

template <int R, int Q, bool M>
__attribute__((target("avx2,fma"), noinline)) void grad_block(const float* g, int64_t ldg,
                                                              const float* d, int64_t k,
                                                              int64_t rows_n, const __m256i* mask,
                                                              float* gc, bool first) {
  __m256 acc[R][Q];
  for (int i = 0; i < R; ++i)
    for (int q = 0; q < Q; ++q)
      acc[i][q] = first ? _mm256_setzero_ps() : _mm256_maskload_ps(gc + i * k + 8 * q, mask[q]);
  for (int64_t nn = 0; nn < rows_n; ++nn) {
    const float* dr = d + nn * k;
    __m256 dv[Q];
    for (int q = 0; q < Q; ++q)
      dv[q] = (M && q == Q - 1) ? _mm256_maskload_ps(dr + 8 * q, mask[q])
                                : _mm256_loadu_ps(dr + 8 * q);
#pragma GCC unroll 4
    for (int i = 0; i < R; ++i) {
      const __m256 gv = _mm256_broadcast_ss(g + i * ldg + nn);
      for (int q = 0; q < Q; ++q) acc[i][q] = _mm256_fmadd_ps(gv, dv[q], acc[i][q]);
    }
  }
  for (int i = 0; i < R; ++i)
    for (int q = 0; q < Q; ++q) _mm256_maskstore_ps(gc + i * k + 8 * q, mask[q], acc[i][q]);
}

// The full block (4 rows × 24 columns), the bulk of the work, with named
// accumulators: with the array form GCC 12 stored every accumulator to the
// stack on each step (seen in perf annotate), halving the throughput.
__attribute__((target("avx2,fma"), noinline)) void grad_block_full(const float* g, int64_t ldg,
                                                                   const float* d, int64_t k,
                                                                   int64_t rows_n, float* gc,
                                                                   bool first) {
  __m256 c00 = _mm256_setzero_ps(), c01 = c00, c02 = c00, c10 = c00, c11 = c00, c12 = c00,
         c20 = c00, c21 = c00, c22 = c00, c30 = c00, c31 = c00, c32 = c00;
  const float *g0 = g, *g1 = g + ldg, *g2 = g + 2 * ldg, *g3 = g + 3 * ldg;
  for (int64_t nn = 0; nn < rows_n; ++nn) {
    const float* dr = d + nn * k;
    const __m256 d0 = _mm256_loadu_ps(dr), d1 = _mm256_loadu_ps(dr + 8),
                 d2 = _mm256_loadu_ps(dr + 16);
    __m256 gv = _mm256_broadcast_ss(g0 + nn);
    c00 = _mm256_fmadd_ps(gv, d0, c00);
    c01 = _mm256_fmadd_ps(gv, d1, c01);
    c02 = _mm256_fmadd_ps(gv, d2, c02);
    gv = _mm256_broadcast_ss(g1 + nn);
    c10 = _mm256_fmadd_ps(gv, d0, c10);
    c11 = _mm256_fmadd_ps(gv, d1, c11);
    c12 = _mm256_fmadd_ps(gv, d2, c12);
    gv = _mm256_broadcast_ss(g2 + nn);
    c20 = _mm256_fmadd_ps(gv, d0, c20);
    c21 = _mm256_fmadd_ps(gv, d1, c21);
    c22 = _mm256_fmadd_ps(gv, d2, c22);
    gv = _mm256_broadcast_ss(g3 + nn);
    c30 = _mm256_fmadd_ps(gv, d0, c30);
    c31 = _mm256_fmadd_ps(gv, d1, c31);
    c32 = _mm256_fmadd_ps(gv, d2, c32);
  }
  const __m256 acc[4][3] = {{c00, c01, c02}, {c10, c11, c12}, {c20, c21, c22}, {c30, c31, c32}};
  for (int i = 0; i < 4; ++i)
    for (int q = 0; q < 3; ++q) {
      float* o = gc + i * k + 8 * q;
      _mm256_storeu_ps(o, first ? acc[i][q] : _mm256_add_ps(_mm256_loadu_ps(o), acc[i][q]));
    }
}

template <int R>
void grad_cols(int64_t q, bool masked, const float* g, int64_t ldg, const float* d, int64_t k,
               int64_t rows_n, const __m256i* mask, float* gc, bool first) {
  if (q == 3 && !masked) return grad_block<R, 3, false>(g, ldg, d, k, rows_n, mask, gc, first);
  if (q == 3) return grad_block<R, 3, true>(g, ldg, d, k, rows_n, mask, gc, first);
  if (q == 2) return grad_block<R, 2, true>(g, ldg, d, k, rows_n, mask, gc, first);
  grad_block<R, 1, true>(g, ldg, d, k, rows_n, mask, gc, first);
}

void blend_backward_avx2(const float* g, int64_t b, int64_t n, const float* d, int64_t k,
                         float* gc) {
  const int64_t rblocks = (b + 3) / 4, cblocks = (k + kCols - 1) / kCols;
  at::parallel_for(0, rblocks, 1, [&](int64_t r0, int64_t r1) {
    for (int64_t n0 = 0; n0 < n; n0 += kChunk) {
      const int64_t rows_n = std::min(kChunk, n - n0);
      for (int64_t cb = 0; cb < cblocks; ++cb) {
        const int64_t c0 = cb * kCols, width = std::min(kCols, k - c0);
        alignas(32) int32_t m[3][8];
        for (int q = 0; q < 3; ++q)
          for (int l = 0; l < 8; ++l) m[q][l] = 8 * q + l < width ? -1 : 0;
        const __m256i* mask = reinterpret_cast<const __m256i*>(m);
        const int64_t qn = (width + 7) / 8;
        const bool masked = width % 8 != 0;
        for (int64_t rb = r0; rb < r1; ++rb) {
          const int64_t i0 = rb * 4, rows = std::min<int64_t>(4, b - i0);
          const float* gp = g + i0 * n + n0;
          const float* dp = d + n0 * k + c0;
          float* out = gc + i0 * k + c0;
          const bool first = n0 == 0;
          switch (rows) {
            case 4:
              if (qn == 3 && !masked)
                grad_block_full(gp, n, dp, k, rows_n, out, first);
              else
                grad_cols<4>(qn, masked, gp, n, dp, k, rows_n, mask, out, first);
              break;
            case 3: grad_cols<3>(qn, masked, gp, n, dp, k, rows_n, mask, out, first); break;
            case 2: grad_cols<2>(qn, masked, gp, n, dp, k, rows_n, mask, out, first); break;
            default: grad_cols<1>(qn, masked, gp, n, dp, k, rows_n, mask, out, first); break;
          }
        }
      }
    }
  });
}
#endif

// out = template + coeffs·dirsᵀ with the kernel; grad_coeffs = grad·dirs.
struct BlendFunction : public torch::autograd::Function<BlendFunction> {
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& coeffs,
                            const at::Tensor& template_flat, const at::Tensor& dirs,
                            const at::Tensor& packed) {
    ctx->saved_data["dirs"] = dirs;
    ctx->saved_data["packed"] = packed;
    const auto a = coeffs.contiguous();
    const int64_t b = a.size(0), k = a.size(1), n = dirs.size(0);
    auto out = torch::empty({b, n}, a.options());
#if MSHAPE_HAVE_AVX512_KERNEL
    const auto t = template_flat.contiguous();
    if (packed.dim() == 3)
      blend_forward_avx512(t.data_ptr<float>(), a.data_ptr<float>(), b, k,
                           packed.data_ptr<float>(), n, out.data_ptr<float>());
    else
      blend_forward_avx2(t.data_ptr<float>(), a.data_ptr<float>(), b, k, packed.data_ptr<float>(),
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
    const auto packed = ctx->saved_data["packed"].toTensor();
#if MSHAPE_HAVE_AVX512_KERNEL
    // OpenBLAS 0.3.21's sgemm for [B,N]·[N,K] with N = 20670, K = 217 spends
    // much of its time packing (sgemm_incopy/itcopy); this kernel reads
    // the directions in place (docs/performance.md).
    if (cpu_has_avx2_fma() && grads[0].size(0) > 0 && packed.dim() == 1) {
      // The padded row-major copy after the panels (pack_blend_dirs): rows
      // of kp = K rounded up to 8 floats start 32-byte aligned, so no row
      // load is split across cache lines (K = 217 rows were ~25 % slower).
      const auto g = grads[0].contiguous();
      const int64_t b = g.size(0), n = dirs.size(0), k = dirs.size(1), kp = (k + 7) / 8 * 8;
      const int64_t panels = (n + kPanel8 - 1) / kPanel8;
      auto gc = torch::empty({b, kp}, g.options());
      blend_backward_avx2(g.data_ptr<float>(), b, n, packed.data_ptr<float>() + panels * k * kPanel8,
                          kp, gc.data_ptr<float>());
      return {gc.narrow(1, 0, k).contiguous(), at::Tensor(), at::Tensor(), at::Tensor()};
    }
    if (cpu_has_avx2_fma() && dirs.is_contiguous() && grads[0].size(0) > 0) {
      const auto g = grads[0].contiguous();
      const int64_t b = g.size(0), n = dirs.size(0), k = dirs.size(1);
      auto gc = torch::empty({b, k}, g.options());
      blend_backward_avx2(g.data_ptr<float>(), b, n, dirs.data_ptr<float>(), k,
                          gc.data_ptr<float>());
      return {gc, at::Tensor(), at::Tensor(), at::Tensor()};
    }
#endif
    return {grads[0].mm(dirs), at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

at::Tensor pack_blend_dirs(const at::Tensor& dirs) {
#if MSHAPE_HAVE_AVX512_KERNEL
  if (!(cpu_has_avx512f() || cpu_has_avx2_fma()) || !dirs.defined() || dirs.dim() != 2 ||
      !dirs.is_cpu() || dirs.scalar_type() != at::kFloat)
    return {};
  torch::NoGradGuard no_grad;
  const int64_t n = dirs.size(0), k = dirs.size(1);
  const int64_t width = cpu_has_avx512f() ? kPanel : kPanel8;
  const int64_t panels = (n + width - 1) / width;
  // [N,K] -> zero-padded [panels·width, K] -> [panels, K, width].
  auto padded = torch::zeros({panels * width, k}, dirs.options());
  padded.narrow(0, 0, n).copy_(dirs);
  auto panel_copy = padded.view({panels, width, k}).transpose(1, 2).contiguous();
  if (width == kPanel) return panel_copy;
  // AVX2: one flat buffer, the panels for the forward and then, 32-byte
  // aligned, dirs zero-padded to [N, K rounded up to 8] for the backward.
  const int64_t kp = (k + 7) / 8 * 8;
  auto rows = torch::zeros({n, kp}, dirs.options());
  rows.narrow(1, 0, k).copy_(dirs);
  return torch::cat({panel_copy.view({-1}), rows.view({-1})});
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
