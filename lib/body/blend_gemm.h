#pragma once
// Blend shapes, v_posed = v_template + coeffs·dirsᵀ, the largest GEMM of the
// body layer ([B, 10+207]·[217, 3V] for SMPL: 143 M multiply-adds at B = 32).
//
// On x86-64 CPUs with AVX-512F the float32 forward runs a kernel of its own
// over a copy of the directions packed in panels of 48 columns (one panel is
// K·48 floats, ~42 KB for SMPL, and stays in L1 while every row block of the
// batch streams past it); OpenBLAS 0.3.21 runs its AVX2 kernels on this
// machine's Zen 5 and takes ~1.7x longer for this shape (docs/performance.md).
// Everything else (float64, CUDA, CPUs without AVX-512) uses torch::addmm.
// The backward is grad_coeffs = grad·dirs (torch::mm), as autograd of addmm
// would compute it; the directions and template get no gradient.

#include <ATen/core/Tensor.h>

namespace mshape::body {

// Panels for blend_shapes() from dirs [N, K] (row-major, float32, CPU), or an
// undefined tensor when the kernel cannot run here (no AVX-512F, other dtype or
// device) so that callers need no checks of their own.
at::Tensor pack_blend_dirs(const at::Tensor& dirs);

// template_flat [N], coeffs [B, K], dirs [N, K] (same dtype and device),
// packed = pack_blend_dirs(dirs) or undefined -> [B, N] = template + coeffs·dirsᵀ.
// Differentiable with respect to coeffs.
at::Tensor blend_shapes(const at::Tensor& template_flat, const at::Tensor& coeffs,
                        const at::Tensor& dirs, const at::Tensor& packed);

}  // namespace mshape::body
