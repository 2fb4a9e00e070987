#pragma once
// Linear blend skinning without gradients on CPUs with AVX-512F (float32):
//   out[b,v] = (Σ_j w[v,j] A[j,b]) · [vp[b,v]; 1]
// with the blended transform T_v never written to memory. The kernel works on
// 16 vertices at a time (one zmm per component of T, two bodies per pass:
// 24 accumulators) and skips the joints whose weights are zero on all 16
// vertices, so sparse weights such as SMPL's (~4 joints per vertex) cost less
// than dense ones, by how many joints 16 consecutive vertices share.
// Torch-free header (raw pointers), used by lbs.cpp's skin_vertices().

#include <cstdint>

namespace mshape::body {

// Whether skin_avx512() can run on this CPU (checked once).
bool skin_avx512_available();

// w [V,J] row-major skinning weights; a [J,B,12] row-major 3x4 transforms
// (joint-major, then body); vp [B,V,3] rest-posed vertices; out [B,V,3].
// All float32, contiguous. Parallel over vertices (at::parallel_for).
// Precondition: skin_avx512_available().
void skin_avx512(const float* w, const float* a, const float* vp, int64_t nv, int64_t nj,
                 int64_t batch, float* out);

}  // namespace mshape::body
