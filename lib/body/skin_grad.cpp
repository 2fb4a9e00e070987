#include "body/skin_grad.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <type_traits>
#include <vector>

#include "body/cpu_features.h"

namespace mshape::body {

namespace {

// Work items are (body, vertex chunk). One chunk per body when the batch is
// large enough to keep every thread busy on its own; small batches split the
// vertices into a fixed number of chunks (a function of the batch only, not
// of the thread count, so sums are taken in the same order on any machine).
// Chunks start at multiples of 8 vertices, the SIMD block.
struct Items {
  int64_t chunks, chunk_len, count;
  Items(int64_t nv, int64_t batch) {
    chunks = batch >= 8 ? 1 : (8 + batch - 1) / batch;
    chunk_len = ((nv + chunks - 1) / chunks + 7) / 8 * 8;
    chunks = chunk_len == 0 ? 1 : (nv + chunk_len - 1) / chunk_len;
    count = batch * std::max<int64_t>(chunks, 1);
  }
};

// --- portable loops (float64, and float32 without AVX2) ---------------------

template <class T>
inline void blend_transform(const T* wv, const T* ab, int64_t nj, T t[12]) {
  for (int c = 0; c < 12; ++c) t[c] = 0;
  for (int64_t j = 0; j < nj; ++j) {
    const T x = wv[j];
    if (x == 0) continue;
    const T* aj = ab + j * 12;
    for (int c = 0; c < 12; ++c) t[c] += x * aj[c];
  }
}

template <class T>
void forward_range(const T* w, const T* ab, const T* vpb, int64_t v0, int64_t v1, int64_t nj,
                   T* outb) {
  for (int64_t v = v0; v < v1; ++v) {
    T t[12];
    blend_transform(w + v * nj, ab, nj, t);
    const T* p = vpb + v * 3;
    T* o = outb + v * 3;
    for (int r = 0; r < 3; ++r)
      o[r] = t[4 * r] * p[0] + t[4 * r + 1] * p[1] + t[4 * r + 2] * p[2] + t[4 * r + 3];
  }
}

// Adds the range's share of ga[b] to part [J,12]; writes gvp of the range.
template <class T>
void backward_range(const T* w, const T* ab, const T* vpb, const T* gb, int64_t v0, int64_t v1,
                    int64_t nj, T* part, T* gvpb) {
  for (int64_t v = v0; v < v1; ++v) {
    const T* wv = w + v * nj;
    const T* p = vpb + v * 3;
    const T* g = gb + v * 3;
    if (gvpb) {
      T t[12];
      blend_transform(wv, ab, nj, t);
      for (int k = 0; k < 3; ++k) gvpb[v * 3 + k] = g[0] * t[k] + g[1] * t[4 + k] + g[2] * t[8 + k];
    }
    T outer[12];
    for (int r = 0; r < 3; ++r) {
      outer[4 * r] = g[r] * p[0];
      outer[4 * r + 1] = g[r] * p[1];
      outer[4 * r + 2] = g[r] * p[2];
      outer[4 * r + 3] = g[r];
    }
    for (int64_t j = 0; j < nj; ++j) {
      const T x = wv[j];
      if (x == 0) continue;
      T* pj = part + j * 12;
      for (int c = 0; c < 12; ++c) pj[c] += x * outer[c];
    }
  }
}

// --- AVX2 + FMA blocks of 8 vertices (float32) ------------------------------

#if MSHAPE_HAVE_AVX512_KERNEL  // x86-64 GCC/Clang: <immintrin.h> and target attributes

// Permutations between 8 interleaved xyz triples (three ymm, 24 floats) and
// one ymm per channel. A blend takes lane i of channel c from the chunk that
// holds flat position 3m + c ≡ i (mod 8); a permute then puts vertex m in
// lane m (and back for stores).
struct Perms {
  alignas(32) int32_t split[3][8];  // channel c, lane m: (3m + c) mod 8
  alignas(32) int32_t join[3][8];   // channel c, lane i: the m with 3m + c ≡ i (mod 8)
  Perms() {
    for (int c = 0; c < 3; ++c)
      for (int m = 0; m < 8; ++m) {
        split[c][m] = (3 * m + c) % 8;
        join[c][(3 * m + c) % 8] = m;
      }
  }
};

// Blend masks (immediates): lanes {0,3,6} = 0x49, {1,4,7} = 0x92, {2,5} = 0x24.
__attribute__((target("avx2,fma"))) inline void load_xyz(const float* p, const Perms& s,
                                                          __m256& x, __m256& y, __m256& z) {
  const __m256 l0 = _mm256_loadu_ps(p), l1 = _mm256_loadu_ps(p + 8),
               l2 = _mm256_loadu_ps(p + 16);
  const __m256i* idx = reinterpret_cast<const __m256i*>(s.split);
  x = _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(l0, l1, 0x92), l2, 0x24),
                               _mm256_load_si256(idx));
  y = _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(l0, l1, 0x24), l2, 0x49),
                               _mm256_load_si256(idx + 1));
  z = _mm256_permutevar8x32_ps(_mm256_blend_ps(_mm256_blend_ps(l0, l1, 0x49), l2, 0x92),
                               _mm256_load_si256(idx + 2));
}

__attribute__((target("avx2,fma"))) inline void store_xyz(float* p, const Perms& s, __m256 x,
                                                           __m256 y, __m256 z) {
  const __m256i* idx = reinterpret_cast<const __m256i*>(s.join);
  const __m256 px = _mm256_permutevar8x32_ps(x, _mm256_load_si256(idx));
  const __m256 py = _mm256_permutevar8x32_ps(y, _mm256_load_si256(idx + 1));
  const __m256 pz = _mm256_permutevar8x32_ps(z, _mm256_load_si256(idx + 2));
  _mm256_storeu_ps(p, _mm256_blend_ps(_mm256_blend_ps(px, py, 0x92), pz, 0x24));
  _mm256_storeu_ps(p + 8, _mm256_blend_ps(_mm256_blend_ps(px, py, 0x24), pz, 0x49));
  _mm256_storeu_ps(p + 16, _mm256_blend_ps(_mm256_blend_ps(px, py, 0x49), pz, 0x92));
}

// The weights of full 8-vertex blocks, transposed to [block][J][8], and per
// block the joints with a non-zero weight on any of its vertices. Built once
// per call and shared by all bodies (V·J floats: 660 KB for SMPL).
struct PackedWeights {
  int64_t blocks = 0;
  std::vector<float> wt;
  std::vector<int> active, count;
  std::vector<uint64_t> mask;  // the active joints as bits (nj <= 64 only)
  PackedWeights(const float* w, int64_t nv, int64_t nj) : blocks(nv / 8) {
    wt.resize(blocks * nj * 8);
    active.resize(blocks * nj);
    count.resize(blocks);
    mask.assign(nj <= 64 ? blocks : 0, 0);
    at::parallel_for(0, blocks, 64, [&](int64_t k0, int64_t k1) {
      for (int64_t k = k0; k < k1; ++k) {
        int n = 0;
        for (int64_t j = 0; j < nj; ++j) {
          bool any = false;
          for (int64_t i = 0; i < 8; ++i) {
            const float x = w[(k * 8 + i) * nj + j];
            wt[(k * nj + j) * 8 + i] = x;
            any |= x != 0.0f;  // NaN counts as non-zero, so it propagates
          }
          if (any) active[k * nj + n++] = static_cast<int>(j);
          if (any && !mask.empty()) mask[k] |= uint64_t(1) << j;
        }
        count[k] = n;
      }
    });
  }
};

// T = Σ_j w_j A_j over the block's active joints: 12 accumulators.
__attribute__((target("avx2,fma"))) inline void block_transform(const PackedWeights& pw,
                                                                 int64_t k, int64_t nj,
                                                                 const float* ab, __m256 t[12]) {
  for (int c = 0; c < 12; ++c) t[c] = _mm256_setzero_ps();
  const float* wb = pw.wt.data() + k * nj * 8;
  const int* act = pw.active.data() + k * nj;
  for (int q = 0; q < pw.count[k]; ++q) {
    const int j = act[q];
    const __m256 wv = _mm256_loadu_ps(wb + j * 8);
    const float* aj = ab + j * 12;
#pragma GCC unroll 12
    for (int c = 0; c < 12; ++c) t[c] = _mm256_fmadd_ps(wv, _mm256_broadcast_ss(aj + c), t[c]);
  }
}

__attribute__((target("avx2,fma"))) void forward_blocks(const PackedWeights& pw, int64_t k0,
                                                         int64_t k1, int64_t nj, const float* ab,
                                                         const float* vpb, float* outb) {
  static const Perms s;
  for (int64_t k = k0; k < k1; ++k) {
    __m256 t[12];
    block_transform(pw, k, nj, ab, t);
    __m256 x, y, z;
    load_xyz(vpb + k * 24, s, x, y, z);
    __m256 o[3];
    for (int r = 0; r < 3; ++r)
      o[r] = _mm256_fmadd_ps(
          t[4 * r], x,
          _mm256_fmadd_ps(t[4 * r + 1], y, _mm256_fmadd_ps(t[4 * r + 2], z, t[4 * r + 3])));
    store_xyz(outb + k * 24, s, o[0], o[1], o[2]);
  }
}

// lanes [J][12][8]: per-lane partial sums of ga[b] over the blocks (kept in L1
// for one body at a time: 9 KB for SMPL); gvpb may be null.
__attribute__((target("avx2,fma"))) void backward_blocks(const PackedWeights& pw, int64_t k0,
                                                          int64_t k1, int64_t nj, const float* ab,
                                                          const float* vpb, const float* gb,
                                                          float* lanes, float* gvpb) {
  static const Perms s;
  int64_t k = k0;
  // Two blocks per pass over the accumulators: the pass is bound by their
  // loads and stores (one of each per joint and component), so sharing them
  // between two blocks' contributions halves that traffic. The components go
  // in two halves of 6 so that both blocks' outer products fit in registers.
  if (!pw.mask.empty()) {
    for (; k + 1 < k1; k += 2) {
      alignas(32) float outer[2][12][8];
      for (int h = 0; h < 2; ++h) {
        __m256 x, y, z, gx, gy, gz;
        load_xyz(vpb + (k + h) * 24, s, x, y, z);
        load_xyz(gb + (k + h) * 24, s, gx, gy, gz);
        if (gvpb) {
          __m256 t[12];
          block_transform(pw, k + h, nj, ab, t);
          __m256 o[3];
          for (int c = 0; c < 3; ++c)
            o[c] = _mm256_fmadd_ps(t[c], gx,
                                   _mm256_fmadd_ps(t[4 + c], gy, _mm256_mul_ps(t[8 + c], gz)));
          store_xyz(gvpb + (k + h) * 24, s, o[0], o[1], o[2]);
        }
        const __m256 g[3] = {gx, gy, gz};
        for (int r = 0; r < 3; ++r) {
          _mm256_store_ps(outer[h][4 * r], _mm256_mul_ps(g[r], x));
          _mm256_store_ps(outer[h][4 * r + 1], _mm256_mul_ps(g[r], y));
          _mm256_store_ps(outer[h][4 * r + 2], _mm256_mul_ps(g[r], z));
          _mm256_store_ps(outer[h][4 * r + 3], g[r]);
        }
      }
      const uint64_t both = pw.mask[k] | pw.mask[k + 1];
      const float* wb0 = pw.wt.data() + k * nj * 8;
      const float* wb1 = wb0 + nj * 8;
      for (int half = 0; half < 2; ++half) {
        __m256 p0[6], p1[6];
        for (int c = 0; c < 6; ++c) {
          p0[c] = _mm256_load_ps(outer[0][half * 6 + c]);
          p1[c] = _mm256_load_ps(outer[1][half * 6 + c]);
        }
        for (uint64_t m = both; m; m &= m - 1) {
          const int j = __builtin_ctzll(m);
          const __m256 w0 = _mm256_loadu_ps(wb0 + j * 8), w1 = _mm256_loadu_ps(wb1 + j * 8);
          float* l = lanes + j * 96 + half * 48;
#pragma GCC unroll 6
          for (int c = 0; c < 6; ++c)
            _mm256_storeu_ps(l + c * 8,
                             _mm256_fmadd_ps(w1, p1[c],
                                             _mm256_fmadd_ps(w0, p0[c], _mm256_loadu_ps(l + c * 8))));
        }
      }
    }
  }
  for (; k < k1; ++k) {
    __m256 x, y, z, gx, gy, gz;
    load_xyz(vpb + k * 24, s, x, y, z);
    load_xyz(gb + k * 24, s, gx, gy, gz);
    if (gvpb) {
      __m256 t[12];
      block_transform(pw, k, nj, ab, t);
      __m256 o[3];
      for (int c = 0; c < 3; ++c)
        o[c] = _mm256_fmadd_ps(t[c], gx, _mm256_fmadd_ps(t[4 + c], gy, _mm256_mul_ps(t[8 + c], gz)));
      store_xyz(gvpb + k * 24, s, o[0], o[1], o[2]);
    }
    const __m256 g[3] = {gx, gy, gz};
    __m256 outer[12];
    for (int r = 0; r < 3; ++r) {
      outer[4 * r] = _mm256_mul_ps(g[r], x);
      outer[4 * r + 1] = _mm256_mul_ps(g[r], y);
      outer[4 * r + 2] = _mm256_mul_ps(g[r], z);
      outer[4 * r + 3] = g[r];
    }
    const float* wb = pw.wt.data() + k * nj * 8;
    const int* act = pw.active.data() + k * nj;
    for (int q = 0; q < pw.count[k]; ++q) {
      const int j = act[q];
      const __m256 wv = _mm256_loadu_ps(wb + j * 8);
      float* l = lanes + j * 96;
#pragma GCC unroll 12
      for (int c = 0; c < 12; ++c)
        _mm256_storeu_ps(l + c * 8, _mm256_fmadd_ps(wv, outer[c], _mm256_loadu_ps(l + c * 8)));
    }
  }
}

#endif

template <class T>
void forward_impl(const T* w, const T* a, const T* vp, int64_t nv, int64_t nj, int64_t batch,
                  T* out, bool simd) {
  if (nv == 0 || batch == 0) return;
  const Items items(nv, batch);
#if MSHAPE_HAVE_AVX512_KERNEL
  if constexpr (std::is_same_v<T, float>) {
    if (simd && cpu_has_avx2_fma()) {
      const PackedWeights pw(w, nv, nj);
      at::parallel_for(0, items.count, 1, [&](int64_t i0, int64_t i1) {
        for (int64_t i = i0; i < i1; ++i) {
          const int64_t b = i / items.chunks, v0 = (i % items.chunks) * items.chunk_len;
          const int64_t v1 = std::min(nv, v0 + items.chunk_len);
          const float* ab = a + b * nj * 12;
          const int64_t kend = std::min(v1 / 8, pw.blocks);
          forward_blocks(pw, v0 / 8, kend, nj, ab, vp + b * nv * 3, out + b * nv * 3);
          forward_range(w, ab, vp + b * nv * 3, std::max(v0, kend * 8), v1, nj, out + b * nv * 3);
        }
      });
      return;
    }
  }
#endif
  (void)simd;
  at::parallel_for(0, items.count, 1, [&](int64_t i0, int64_t i1) {
    for (int64_t i = i0; i < i1; ++i) {
      const int64_t b = i / items.chunks, v0 = (i % items.chunks) * items.chunk_len;
      const int64_t v1 = std::min(nv, v0 + items.chunk_len);
      forward_range(w, a + b * nj * 12, vp + b * nv * 3, v0, v1, nj, out + b * nv * 3);
    }
  });
}

template <class T>
void backward_impl(const T* w, const T* a, const T* vp, const T* g, int64_t nv, int64_t nj,
                   int64_t batch, T* ga, T* gvp, bool simd) {
  std::fill(ga, ga + batch * nj * 12, T(0));
  if (nv == 0 || batch == 0) return;
  const Items items(nv, batch);
  // Per item: its share of ga[b], summed over chunks in order afterwards.
  std::vector<T> parts(items.count * nj * 12, T(0));
  bool done = false;
#if MSHAPE_HAVE_AVX512_KERNEL
  if constexpr (std::is_same_v<T, float>) {
    if (simd && cpu_has_avx2_fma()) {
      const PackedWeights pw(w, nv, nj);
      at::parallel_for(0, items.count, 1, [&](int64_t i0, int64_t i1) {
        std::vector<float> lanes(nj * 96);
        for (int64_t i = i0; i < i1; ++i) {
          const int64_t b = i / items.chunks, v0 = (i % items.chunks) * items.chunk_len;
          const int64_t v1 = std::min(nv, v0 + items.chunk_len);
          const float* ab = a + b * nj * 12;
          float* part = parts.data() + i * nj * 12;
          float* gvpb = gvp ? gvp + b * nv * 3 : nullptr;
          std::fill(lanes.begin(), lanes.end(), 0.0f);
          const int64_t kend = std::min(v1 / 8, pw.blocks);
          backward_blocks(pw, v0 / 8, kend, nj, ab, vp + b * nv * 3, g + b * nv * 3,
                          lanes.data(), gvpb);
          for (int64_t jc = 0; jc < nj * 12; ++jc) {
            float s = 0;
            for (int l = 0; l < 8; ++l) s += lanes[jc * 8 + l];
            part[jc] = s;
          }
          backward_range(w, ab, vp + b * nv * 3, g + b * nv * 3, std::max(v0, kend * 8), v1, nj,
                         part, gvpb);
        }
      });
      done = true;
    }
  }
#endif
  (void)simd;
  if (!done) {
    at::parallel_for(0, items.count, 1, [&](int64_t i0, int64_t i1) {
      for (int64_t i = i0; i < i1; ++i) {
        const int64_t b = i / items.chunks, v0 = (i % items.chunks) * items.chunk_len;
        const int64_t v1 = std::min(nv, v0 + items.chunk_len);
        backward_range(w, a + b * nj * 12, vp + b * nv * 3, g + b * nv * 3, v0, v1, nj,
                       parts.data() + i * nj * 12, gvp ? gvp + b * nv * 3 : nullptr);
      }
    });
  }
  for (int64_t i = 0; i < items.count; ++i) {
    T* gab = ga + (i / items.chunks) * nj * 12;
    const T* part = parts.data() + i * nj * 12;
    for (int64_t jc = 0; jc < nj * 12; ++jc) gab[jc] += part[jc];
  }
}

}  // namespace

bool skin_avx2_available() { return cpu_has_avx2_fma(); }

void skin_forward(const float* w, const float* a, const float* vp, int64_t nv, int64_t nj,
                  int64_t batch, float* out, bool simd) {
  forward_impl(w, a, vp, nv, nj, batch, out, simd);
}
void skin_forward(const double* w, const double* a, const double* vp, int64_t nv, int64_t nj,
                  int64_t batch, double* out, bool simd) {
  forward_impl(w, a, vp, nv, nj, batch, out, simd);
}
void skin_backward(const float* w, const float* a, const float* vp, const float* g, int64_t nv,
                   int64_t nj, int64_t batch, float* ga, float* gvp, bool simd) {
  backward_impl(w, a, vp, g, nv, nj, batch, ga, gvp, simd);
}
void skin_backward(const double* w, const double* a, const double* vp, const double* g,
                   int64_t nv, int64_t nj, int64_t batch, double* ga, double* gvp, bool simd) {
  backward_impl(w, a, vp, g, nv, nj, batch, ga, gvp, simd);
}

}  // namespace mshape::body
