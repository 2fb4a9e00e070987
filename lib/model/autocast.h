#pragma once
// Mixed precision for the encoder: an RAII scope under which ops on one
// device type run under LibTorch's autocast with a lower-precision dtype
// (convolutions and matrix products in bf16, reductions and normalisations as
// autocast's policy lists them). The one place that speaks to the autocast
// API, whose spelling changed in LibTorch 2.4 (per-device-type functions
// instead of the CPU/GPU pairs of 1.13); both are handled here.
//
// Scopes nest; the outermost one clears autocast's cast cache on exit, and
// each restores the enabled flag and dtype it found. Thread-local, like
// autocast itself.

#include <c10/core/DeviceType.h>
#include <c10/core/ScalarType.h>

#include <string>

namespace mshape::model {

class AutocastScope {
 public:
  // device: kCPU or kCUDA; dtype: kBFloat16 (kHalf on CUDA also works).
  AutocastScope(c10::DeviceType device, c10::ScalarType dtype);
  ~AutocastScope();
  AutocastScope(const AutocastScope&) = delete;
  AutocastScope& operator=(const AutocastScope&) = delete;

 private:
  c10::DeviceType device_;
  bool was_enabled_ = false;
  c10::ScalarType was_dtype_ = c10::kFloat;
};

}  // namespace mshape::model
