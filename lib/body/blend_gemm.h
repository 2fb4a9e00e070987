#pragma once
// Blend shapes, v_posed = v_template + coeffs·dirsᵀ, the largest GEMM of the
// body layer ([B, 10+207]·[217, 3V] for SMPL: 143 M multiply-adds at B = 32).
//
// On x86-64 CPUs with AVX-512F the float32 forward runs a kernel of its own
// over a copy of the directions packed in panels of 48 columns (one panel is
// K·48 floats, ~42 KB for SMPL, and stays in L1 while every row block of the
// batch streams past it); OpenBLAS 0.3.21 runs its AVX2 kernels on this
// machine's Zen 5 and takes ~1.7x longer for this shape (docs/performance.md).
// On CPUs with AVX2+FMA but not AVX-512F the same scheme runs with panels of
// 16 columns. Everything else (float64, CUDA, other CPUs) uses torch::addmm.
// The backward is grad_coeffs = grad·dirs, as autograd of addmm would compute
// it, by a kernel of its own on the row-major dirs (AVX2+FMA CPUs, float32)
// or torch::mm; the directions and template get no gradient.

#include <ATen/core/Tensor.h>

namespace mshape::body {

// Packed copies of dirs [N, K] (row-major, float32, CPU) for blend_shapes(),
// an opaque tensor: [panels, K, 48] on AVX-512F CPUs; on AVX2+FMA ones a flat
// buffer with 16-column panels and a copy padded to [N, K rounded up to 8]
// for the backward (twice dirs' size); or an undefined tensor when no kernel
// can run here (other CPU, dtype or device) so that callers need no checks of
// their own.
at::Tensor pack_blend_dirs(const at::Tensor& dirs);

// template_flat [N], coeffs [B, K], dirs [N, K] (same dtype and device),
// packed = pack_blend_dirs(dirs) or undefined -> [B, N] = template + coeffs·dirsᵀ.
// Differentiable with respect to coeffs.
at::Tensor blend_shapes(const at::Tensor& template_flat, const at::Tensor& coeffs,
                        const at::Tensor& dirs, const at::Tensor& packed);

}  // namespace mshape::body
