#include "core/runtime.h"

#include "core/torch_api.h"

#include "core/error.h"
#include "core/log.h"
#include "core/memory.h"
#include "core/threads.h"

namespace mshape {

void RuntimeOptions::check() const {
  MSHAPE_CHECK(threads >= 0, "threads must be >= 0 (0 = all cores), got ", threads);
  MSHAPE_CHECK(blas_threads >= 0, "blas_threads must be >= 0 (0 = same as threads), got ",
               blas_threads);
  check_log_level(log_level);
  bool device_ok = device == "cpu" || device == "auto" || device == "cuda" ||
                   (device.rfind("cuda:", 0) == 0 && device.size() > 5 &&
                    device.find_first_not_of("0123456789", 5) == std::string::npos);
  MSHAPE_CHECK(device_ok, "device must be cpu, cuda, cuda:N or auto, got '", device, "'");
}

c10::Device apply_runtime(const RuntimeOptions& options) {
  options.check();
  set_log_level(options.log_level);
  set_num_threads(options.threads, options.blas_threads);
  if (options.keep_freed_memory) keep_freed_memory();
  torch::manual_seed(static_cast<uint64_t>(options.seed));
  return resolve_device(options.device);
}

}  // namespace mshape
