#pragma once
// CPU feature checks for the body layer's hand-written kernels (checked once).

namespace mshape::body {

// Whether this x86-64 CPU runs AVX-512F code (false on other architectures and
// compilers, where the kernels are not built).
inline bool cpu_has_avx512f() {
#if defined(__x86_64__) && defined(__GNUC__)
  static const bool has = __builtin_cpu_supports("avx512f");
  return has;
#else
  return false;
#endif
}

}  // namespace mshape::body
