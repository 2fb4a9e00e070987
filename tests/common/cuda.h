#pragma once
// CUDA tests ([cuda]): they run only where this LibTorch build sees a CUDA
// device and are skipped loudly otherwise (Catch2 v2 has no SKIP: a WARN
// naming the test, then return, so the test counts as passed with a warning
// in the output; scripts/gpu/run.sh greps for "SKIPPED").

#include <torch/cuda.h>

#define MSHAPE_REQUIRE_CUDA()                                                              \
  do {                                                                                     \
    if (!torch::cuda::is_available()) {                                                    \
      WARN("SKIPPED: no CUDA device (or a CPU-only LibTorch); this [cuda] test runs on "   \
           "the GPU machine, scripts/gpu/run.sh");                                         \
      return;                                                                              \
    }                                                                                      \
  } while (0)
