#pragma once
// The part of the LibTorch C++ API that the project's translation units use by
// default, and the content of the shared precompiled header (cmake/mshape.cmake):
//   - tensors, dtypes, devices and the autograd-aware factories (torch/types.h);
//   - NoGradGuard, manual_seed, set_num_threads (torch/utils.h);
//   - nn::Module, ModuleHolder and TORCH_MODULE (torch/nn/module.h, torch/nn/pimpl.h);
//   - torch::save / torch::load and the archives (torch/serialize.h).
//
// Include this instead of <torch/torch.h>. A translation unit that needs more
// (nn layers, nn::functional, optimisers, torch::cuda, c10d) includes those
// headers itself, next to this one.
//
// Why not <torch/torch.h>: GCC does not perform a precompiled header's pending
// template instantiations when it builds the PCH, so every translation unit
// redoes them at its end. For <torch/torch.h> that is ~8.5 s of CPU per
// translation unit, most of it from torch/nn.h (every layer and functional);
// for this set ~3 s (g++ 12 -O3, -ftime-report "phase lang. deferred", measured
// on an empty TU; docs/performance.md "Build time"). Over ~150 translation units
// that is about a third of a clean build.
#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>
#include <torch/serialize.h>
#include <torch/types.h>
#include <torch/utils.h>
