#pragma once
// Process-wide runtime settings every app exposes under the config key
// `runtime`: threads, device, seed and log level.
//
//   runtime:
//     threads: 0        # 0 = all cores
//     blas_threads: 1   # OpenBLAS pool (see core/threads.cpp); 0 = same as threads
//     device: auto      # cpu | cuda | cuda:N | auto
//     seed: 0
//     log_level: info
//     keep_freed_memory: true   # core/memory.h (glibc heap policy)
//     autocast: off     # off | bf16 (encoder mixed precision, model/autocast.h)

#include <cstdint>
#include <string>

#include "core/device.h"
#include "core/options.h"

namespace mshape {

// Mixed precision of the encoder (RuntimeOptions::autocast).
enum class Autocast { kOff, kBf16 };
MSHAPE_ENUM_NAMES(Autocast, {Autocast::kOff, "off"}, {Autocast::kBf16, "bf16"})

struct RuntimeOptions {
  int threads = 0;
  int blas_threads = 1;
  std::string device = "auto";
  int64_t seed = 0;
  std::string log_level = "info";
  // core/memory.h: reuse freed heap memory instead of returning it to the OS
  // (3x faster 256² training steps here); the process keeps its peak heap.
  bool keep_freed_memory = true;
  // Mixed precision: off (float32 throughout) or bf16 (the encoder under
  // bf16 autocast, model/autocast.h; head, body layer and losses float32).
  // Read by the trainer; a GPU option (on this CPU build bf16 is slower).
  Autocast autocast = Autocast::kOff;

  void visit(OptionsVisitor& v) {
    v.field("threads", threads);
    v.field("blas_threads", blas_threads);
    v.field("device", device);
    v.field("seed", seed);
    v.field("log_level", log_level);
    v.field("keep_freed_memory", keep_freed_memory);
    v.field("autocast", autocast);
  }
  // Rejects negative thread counts, unknown device strings and log levels.
  void check() const;
};

// Applies the options: log level of the default logger, thread counts
// (core/threads.h), torch's global seed (torch::manual_seed(seed), so ops
// without an explicit generator are reproducible too), the heap policy
// (core/memory.h, when keep_freed_memory); resolves and returns
// the device (core/device.h).
c10::Device apply_runtime(const RuntimeOptions& options);

}  // namespace mshape
