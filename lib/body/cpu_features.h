#pragma once
// CPU features for the body layer's hand-written kernels.
//
// MSHAPE_HAVE_AVX512_KERNEL is 1 where the AVX-512F and AVX2+FMA kernels are
// compiled (x86-64 with GCC or Clang: they use target attributes and
// <immintrin.h>), 0 elsewhere; cpu_has_avx512f() and cpu_has_avx2_fma() say
// whether this CPU can run them.

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define MSHAPE_HAVE_AVX512_KERNEL 1
#else
#define MSHAPE_HAVE_AVX512_KERNEL 0
#endif

namespace mshape::body {

// Whether this CPU runs AVX-512F code (checked once; false where the kernels
// are not compiled).
inline bool cpu_has_avx512f() {
#if MSHAPE_HAVE_AVX512_KERNEL
  static const bool has = __builtin_cpu_supports("avx512f");
  return has;
#else
  return false;
#endif
}

// Whether this CPU runs AVX2 with FMA (checked once; false where the kernels
// are not compiled).
inline bool cpu_has_avx2_fma() {
#if MSHAPE_HAVE_AVX512_KERNEL
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}

}  // namespace mshape::body
