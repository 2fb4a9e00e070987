#pragma once
// Device selection: the one place that turns a user's device string into a
// torch device, so every app and library agrees on its meaning.

#include <string>

#include <c10/core/Device.h>

namespace mshape {

// "cpu"; "cuda" (= cuda:0); "cuda:N"; "auto" (cuda:0 if CUDA is available,
// else cpu). Throws mshape::Error for other strings, for "cuda"/"cuda:N" when
// this build or machine has no CUDA device, and for N out of range. Logs the
// choice at info level. c10::Device is torch::Device.
c10::Device resolve_device(const std::string& spec);

// Whether this LibTorch build sees at least one CUDA device.
bool cuda_available();

}  // namespace mshape
