#include "core/threads.h"

#include <dlfcn.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <thread>

#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

namespace mshape {

int hardware_threads() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof(set), &set) == 0) {
    int n = CPU_COUNT(&set);
    if (n > 0) return n;
  }
  return std::max(1u, std::thread::hardware_concurrency());
}

namespace {

// OpenBLAS (libopenblas0-pthread on Debian, which the system libblas.so.3
// resolves to) keeps its own pthread pool, separate from torch's OpenMP pool.
// Torch calls BLAS from inside its parallel regions (batched matmul, im2col
// convolutions, per-sample ops), so with both pools at N threads up to N*N
// threads compete for N cores and throughput collapses. One BLAS thread
// and torch's intra-op pool doing the parallel work is the safe default;
// callers that run a few large GEMMs outside any parallel region can ask for
// more. Looked up with dlsym so there is no link dependency on OpenBLAS
// (another BLAS, or none, is simply left alone).
bool set_openblas_threads(int n) {
  using SetFn = void (*)(int);
  auto fn = reinterpret_cast<SetFn>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (fn == nullptr) return false;
  fn(n);
  return true;
}

std::atomic<bool> interop_set{false};

}  // namespace

int set_num_threads(int n, int blas_threads) {
  if (n <= 0) n = hardware_threads();
  at::set_num_threads(n);
  // at::set_num_interop_threads throws if called twice or after the inter-op
  // pool has started; guard it so set_num_threads may be called repeatedly.
  bool expected = false;
  if (interop_set.compare_exchange_strong(expected, true)) {
    try {
      at::set_num_interop_threads(n);
    } catch (const std::exception& e) {
      spdlog::debug("inter-op threads left at {}: {}", at::get_num_interop_threads(), e.what());
    }
  }
  if (blas_threads <= 0) blas_threads = n;
  bool blas = set_openblas_threads(blas_threads);
  if (blas) {
    spdlog::info("threads: {} intra-op, {} inter-op, {} OpenBLAS", at::get_num_threads(),
                 at::get_num_interop_threads(), blas_threads);
  } else {
    spdlog::info("threads: {} intra-op, {} inter-op", at::get_num_threads(),
                 at::get_num_interop_threads());
  }
  return at::get_num_threads();
}

int num_threads() { return at::get_num_threads(); }

}  // namespace mshape
