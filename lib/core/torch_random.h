#pragma once
// Torch CPU generators from the seeds of core/random.h, for torch ops that take
// a generator (torch::randn(..., gen), tensor.normal_(..., gen)). Separate from
// random.h because it needs ATen headers.

#include <cstdint>

#include <ATen/core/Generator.h>

namespace mshape {

// A fresh CPU generator seeded with `seed` (torch's
// mt19937-based CPUGeneratorImpl); same seed, same sequence.
at::Generator make_cpu_generator(uint64_t seed);

// make_cpu_generator(derive_seed(seed, stream, index)).
at::Generator make_cpu_generator(uint64_t seed, uint64_t stream, uint64_t index);

}  // namespace mshape
