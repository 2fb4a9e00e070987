#include "core/memory.h"

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace mshape {

bool keep_freed_memory() {
#if defined(__GLIBC__)
  // M_MMAP_MAX 0: large blocks come from the heap (brk or per-thread arenas)
  // and are reused after free(). M_TRIM_THRESHOLD: never give the heap top
  // back. M_TOP_PAD: grow the heap in 64 MB steps (untouched pages cost nothing).
  const bool ok = mallopt(M_MMAP_MAX, 0) == 1 &&
                  mallopt(M_TRIM_THRESHOLD, 1 << 30) == 1 &&  // int: 1 GB is plenty
                  mallopt(M_TOP_PAD, 64 << 20) == 1;
  return ok;
#else
  return false;
#endif
}

}  // namespace mshape
