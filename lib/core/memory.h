#pragma once
// Process-wide heap policy for tensor-heavy loops.
//
// glibc serves blocks above its mmap threshold (128 KB, adapting up to 32 MB)
// with fresh mmap() calls and returns them with munmap(), and trims the heap
// top back to the OS. A training step allocates and frees the same large
// activation tensors every iteration, so every step page-faults its whole
// working set in again; on this project's VM a page fault is expensive enough
// that this was ~70 % of a 256² ResNet-18 training step (docs/performance.md:
// 5.2 -> 17.1 samples/s on two threads). keep_freed_memory() tells glibc to
// keep freed memory for reuse instead: no mmap for large blocks, no trimming.
// The process then holds its peak heap until it exits.
//
// Call it once, early (before the large allocations); a no-op on non-glibc
// C libraries. Returns whether the policy was applied.

namespace mshape {

bool keep_freed_memory();

}  // namespace mshape
