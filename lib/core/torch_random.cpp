#include "core/torch_random.h"

#include <ATen/CPUGeneratorImpl.h>

#include "core/random.h"

namespace mshape {

at::Generator make_cpu_generator(uint64_t seed) {
  return at::make_generator<at::CPUGeneratorImpl>(seed);
}

at::Generator make_cpu_generator(uint64_t seed, uint64_t stream, uint64_t index) {
  return make_cpu_generator(derive_seed(seed, stream, index));
}

}  // namespace mshape
