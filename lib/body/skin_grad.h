#pragma once
// Linear blend skinning with gradients, as two fused kernels that never write
// the blended per-vertex transforms T_bv = Σ_j w_vj A_bj to memory:
//
//   forward:  out[b,v] = T_bv · [vp[b,v]; 1]
//   backward: given g = dL/dout,
//             gvp[b,v] = T_bv[:, :3]ᵀ · g[b,v]
//             ga[b,j]  = Σ_v w_vj · g[b,v] ⊗ [vp[b,v]; 1]   (a 3x4 block per joint)
//
// The backward recomputes T_bv instead of saving it. Joints with a zero weight
// on a vertex are skipped (SMPL's weights are sparse); a NaN weight is not
// zero, so it propagates. The weights themselves get no gradient.
//
// float32 runs blocks of 8 vertices in AVX2+FMA registers where the CPU has
// them; float64 (and float32 elsewhere, or with simd = false) runs a portable
// loop with the same order of work. Results do not depend on the thread count.
// Torch-free header (raw pointers), used by lbs.cpp's skin_vertices().
//
// Layouts, all row-major and contiguous:
//   w [V,J] skinning weights; a [B,J,12] 3x4 transforms (rel_transforms
//   [B,J,3,4]); vp, out, g, gvp [B,V,3]; ga [B,J,12].

#include <cstdint>

namespace mshape::body {

// Whether the AVX2+FMA blocks can run on this CPU (checked once).
bool skin_avx2_available();

void skin_forward(const float* w, const float* a, const float* vp, int64_t nv, int64_t nj,
                  int64_t batch, float* out, bool simd = true);
void skin_forward(const double* w, const double* a, const double* vp, int64_t nv, int64_t nj,
                  int64_t batch, double* out, bool simd = true);

// ga is overwritten; gvp is overwritten, or skipped when null.
void skin_backward(const float* w, const float* a, const float* vp, const float* g, int64_t nv,
                   int64_t nj, int64_t batch, float* ga, float* gvp, bool simd = true);
void skin_backward(const double* w, const double* a, const double* vp, const double* g,
                   int64_t nv, int64_t nj, int64_t batch, double* ga, double* gvp,
                   bool simd = true);

}  // namespace mshape::body
