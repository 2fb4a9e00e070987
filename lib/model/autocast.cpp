#include "model/autocast.h"

#include <ATen/autocast_mode.h>
#include <torch/version.h>

#include "core/error.h"

// LibTorch 2.4 replaced set_cpu_enabled / set_enabled (CUDA) and their dtype
// setters by set_autocast_enabled(device_type, ...) / set_autocast_dtype(...);
// the old names became deprecated wrappers and may be gone in later releases.
#if TORCH_VERSION_MAJOR > 2 || (TORCH_VERSION_MAJOR == 2 && TORCH_VERSION_MINOR >= 4)
#define MSHAPE_AUTOCAST_PER_DEVICE 1
#else
#define MSHAPE_AUTOCAST_PER_DEVICE 0
#endif

namespace mshape::model {

namespace {
bool enabled(c10::DeviceType d) {
#if MSHAPE_AUTOCAST_PER_DEVICE
  return at::autocast::is_autocast_enabled(d);
#else
  return d == c10::DeviceType::CPU ? at::autocast::is_cpu_enabled() : at::autocast::is_enabled();
#endif
}
c10::ScalarType dtype(c10::DeviceType d) {
#if MSHAPE_AUTOCAST_PER_DEVICE
  return at::autocast::get_autocast_dtype(d);
#else
  return d == c10::DeviceType::CPU ? at::autocast::get_autocast_cpu_dtype()
                                   : at::autocast::get_autocast_gpu_dtype();
#endif
}
void set(c10::DeviceType d, bool on, c10::ScalarType t) {
#if MSHAPE_AUTOCAST_PER_DEVICE
  at::autocast::set_autocast_enabled(d, on);
  at::autocast::set_autocast_dtype(d, t);
#else
  if (d == c10::DeviceType::CPU) {
    at::autocast::set_cpu_enabled(on);
    at::autocast::set_autocast_cpu_dtype(t);
  } else {
    at::autocast::set_enabled(on);
    at::autocast::set_autocast_gpu_dtype(t);
  }
#endif
}
}  // namespace

AutocastScope::AutocastScope(c10::DeviceType device, c10::ScalarType dt) : device_(device) {
  TORCH_CHECK(device == c10::DeviceType::CPU || device == c10::DeviceType::CUDA,
              "AutocastScope: device type must be CPU or CUDA, got ", device);
  TORCH_CHECK(dt == c10::kBFloat16 || dt == c10::kHalf,
              "AutocastScope: dtype must be bfloat16 or float16, got ", dt);
  was_enabled_ = enabled(device);
  was_dtype_ = dtype(device);
  set(device, true, dt);
  at::autocast::increment_nesting();
}

AutocastScope::~AutocastScope() {
  if (at::autocast::decrement_nesting() == 0) at::autocast::clear_cache();
  set(device_, was_enabled_, was_dtype_);
}

}  // namespace mshape::model
