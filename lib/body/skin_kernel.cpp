#include "body/skin_kernel.h"

#include <ATen/Parallel.h>
#include <c10/util/Exception.h>

#include <algorithm>
#include <vector>

#include "body/cpu_features.h"

namespace mshape::body {

#if MSHAPE_HAVE_AVX512_KERNEL

bool skin_avx512_available() { return cpu_has_avx512f(); }

namespace {

constexpr int kLanes = 16;  // vertices per block: one zmm

// Index vectors for _mm512_permutex2var_ps that turn 16 xyz triples held in
// three zmm (48 interleaved floats) into x, y and z vectors and back, each in
// two two-source permutes.
struct Shuffles {
  alignas(64) int32_t split01[3][kLanes];  // channel c: from (chunk 0 || chunk 1)
  alignas(64) int32_t split2[3][kLanes];   // ... then keep, or take from chunk 2
  alignas(64) int32_t join_xy[3][kLanes];  // chunk q: from (x || y)
  alignas(64) int32_t join_z[3][kLanes];   // ... then keep, or take from z
  Shuffles() {
    for (int c = 0; c < 3; ++c)
      for (int i = 0; i < kLanes; ++i) {
        const int f = 3 * i + c;  // flat position of vertex i, channel c
        split01[c][i] = f < 32 ? f : 0;
        split2[c][i] = f < 32 ? i : 16 + (f - 32);
      }
    for (int q = 0; q < 3; ++q)
      for (int e = 0; e < kLanes; ++e) {
        const int f = 16 * q + e, i = f / 3, c = f % 3;
        join_xy[q][e] = c == 0 ? i : c == 1 ? 16 + i : 0;
        join_z[q][e] = c == 2 ? 16 + i : e;
      }
  }
};

// NB bodies (1 or 2) × 16 vertices: 12·NB accumulators T_c = Σ_j w_j A_j,c
// over the block's active joints, then out = T·[x, y, z, 1].
//   wt: [J][16] the block's weights, transposed; a: A of the first body, joint
//   stride a_stride; vp/out: the block's first vertex of the first body, body
//   stride body_stride floats; mask: valid floats of the three 16-float chunks.
template <int NB>
__attribute__((target("avx512f"))) inline void skin_block(
    const float* wt, const int* active, int num_active, const float* a, int64_t a_stride,
    const float* vp, float* out, int64_t body_stride, const __mmask16 mask[3], const Shuffles& s) {
  __m512 acc[NB][12];
  for (int n = 0; n < NB; ++n)
    for (int c = 0; c < 12; ++c) acc[n][c] = _mm512_setzero_ps();
  for (int t = 0; t < num_active; ++t) {
    const int j = active[t];
    const __m512 wv = _mm512_loadu_ps(wt + j * kLanes);
    const float* aj = a + j * a_stride;
#pragma GCC unroll 24
    for (int n = 0; n < NB; ++n)
      for (int c = 0; c < 12; ++c)
        acc[n][c] = _mm512_fmadd_ps(wv, _mm512_set1_ps(aj[n * 12 + c]), acc[n][c]);
  }
  for (int n = 0; n < NB; ++n) {
    const float* p = vp + n * body_stride;
    // The next block of this body (192 bytes on): each body is its own
    // stream, 32 at B = 32, more than the hardware prefetchers follow.
    for (int off = 48; off < 96; off += 16) {
      _mm_prefetch(reinterpret_cast<const char*>(p + off), _MM_HINT_T0);
      _mm_prefetch(reinterpret_cast<const char*>(out + n * body_stride + off), _MM_HINT_T0);
    }
    _mm_prefetch(reinterpret_cast<const char*>(p + 95), _MM_HINT_T0);
    _mm_prefetch(reinterpret_cast<const char*>(out + n * body_stride + 95), _MM_HINT_T0);
    const __m512 l0 = _mm512_maskz_loadu_ps(mask[0], p);
    const __m512 l1 = _mm512_maskz_loadu_ps(mask[1], p + 16);
    const __m512 l2 = _mm512_maskz_loadu_ps(mask[2], p + 32);
    __m512 xyz[3], o[3];
    for (int c = 0; c < 3; ++c) {
      const __m512 t = _mm512_permutex2var_ps(l0, _mm512_load_si512(s.split01[c]), l1);
      xyz[c] = _mm512_permutex2var_ps(t, _mm512_load_si512(s.split2[c]), l2);
    }
    for (int r = 0; r < 3; ++r) {  // row r of the 3x4 transform
      const __m512* tr = acc[n] + 4 * r;
      o[r] = _mm512_fmadd_ps(tr[0], xyz[0],
                             _mm512_fmadd_ps(tr[1], xyz[1], _mm512_fmadd_ps(tr[2], xyz[2], tr[3])));
    }
    float* q = out + n * body_stride;
    for (int k = 0; k < 3; ++k) {
      const __m512 t = _mm512_permutex2var_ps(o[0], _mm512_load_si512(s.join_xy[k]), o[1]);
      _mm512_mask_storeu_ps(q + 16 * k, mask[k],
                            _mm512_permutex2var_ps(t, _mm512_load_si512(s.join_z[k]), o[2]));
    }
  }
}

__attribute__((target("avx512f"))) void skin_blocks(int64_t k0, int64_t k1, const float* w,
                                                    const float* a, const float* vp, int64_t nv,
                                                    int64_t nj, int64_t batch, float* out) {
  static const Shuffles shuffles;
  std::vector<float> wt(nj * kLanes);
  std::vector<int> active(nj);
  const int64_t a_stride = batch * 12, body_stride = nv * 3;
  for (int64_t k = k0; k < k1; ++k) {
    const int64_t v0 = k * kLanes;
    const int64_t r = std::min<int64_t>(kLanes, nv - v0);
    // Transpose the block's weights and list the joints that act on it.
    int num_active = 0;
    for (int64_t j = 0; j < nj; ++j) {
      bool any = false;
      for (int64_t i = 0; i < kLanes; ++i) {
        const float x = i < r ? w[(v0 + i) * nj + j] : 0.0f;
        wt[j * kLanes + i] = x;
        any |= x != 0.0f;  // NaN counts as non-zero, so it propagates
      }
      if (any) active[num_active++] = static_cast<int>(j);
    }
    __mmask16 mask[3];
    for (int q = 0; q < 3; ++q) {
      const int64_t left = 3 * r - 16 * q;
      mask[q] = left >= 16  ? __mmask16(0xFFFF)
                : left <= 0 ? __mmask16(0)
                            : __mmask16((1u << left) - 1);
    }
    int64_t b = 0;
    for (; b + 2 <= batch; b += 2)
      skin_block<2>(wt.data(), active.data(), num_active, a + b * 12, a_stride,
                    vp + b * body_stride + v0 * 3, out + b * body_stride + v0 * 3, body_stride,
                    mask, shuffles);
    if (b < batch)
      skin_block<1>(wt.data(), active.data(), num_active, a + b * 12, a_stride,
                    vp + b * body_stride + v0 * 3, out + b * body_stride + v0 * 3, body_stride,
                    mask, shuffles);
  }
}

}  // namespace

void skin_avx512(const float* w, const float* a, const float* vp, int64_t nv, int64_t nj,
                 int64_t batch, float* out) {
  const int64_t blocks = (nv + kLanes - 1) / kLanes;
  // Grain: 8 blocks (128 vertices) per task.
  at::parallel_for(0, blocks, 8, [&](int64_t k0, int64_t k1) {
    skin_blocks(k0, k1, w, a, vp, nv, nj, batch, out);
  });
}

#else

bool skin_avx512_available() { return false; }

void skin_avx512(const float*, const float*, const float*, int64_t, int64_t, int64_t, float*) {
  TORCH_INTERNAL_ASSERT(false, "skin_avx512 called on a build without AVX-512 support");
}

#endif

}  // namespace mshape::body
