#pragma once
// Thread count for LibTorch and the BLAS underneath it. LibTorch as packaged
// here starts with one intra-op thread, so apps call set_num_threads() once at
// start-up (apply_runtime() in core/runtime.h does).

namespace mshape {

// Number of cores this process may run on (CPU affinity / cgroup aware where
// the OS exposes it through sched_getaffinity), at least 1.
int hardware_threads();

// Sets torch's intra-op pool to `n` threads (n <= 0: hardware_threads()) and,
// on the first call only, the inter-op pool to the same count (torch allows
// that once, before any inter-op work). Sets OpenBLAS's own pool, if OpenBLAS
// is loaded, to `blas_threads` (<= 0: same as n; default 1, see threads.cpp).
// Logs the counts at info level and returns the intra-op count used.
int set_num_threads(int n, int blas_threads = 1);

// Current intra-op thread count of torch.
int num_threads();

}  // namespace mshape
