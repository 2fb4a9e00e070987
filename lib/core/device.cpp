#include "core/device.h"

#include <cctype>

#include <spdlog/spdlog.h>
#include <torch/cuda.h>

#include "core/error.h"

namespace mshape {

bool cuda_available() { return torch::cuda::is_available(); }

c10::Device resolve_device(const std::string& spec) {
  if (spec == "cpu") {
    spdlog::info("device: cpu");
    return c10::Device(c10::kCPU);
  }
  if (spec == "auto") {
    if (cuda_available()) {
      spdlog::info("device: cuda:0 (auto; {} CUDA device(s))", torch::cuda::device_count());
      return c10::Device(c10::kCUDA, 0);
    }
    spdlog::info("device: cpu (auto; no CUDA device)");
    return c10::Device(c10::kCPU);
  }
  int index = 0;
  if (spec.rfind("cuda", 0) == 0) {
    std::string rest = spec.substr(4);
    if (!rest.empty()) {
      bool digits = rest.size() >= 2 && rest[0] == ':' && rest.size() <= 4;
      for (size_t i = 1; digits && i < rest.size(); ++i)
        digits = std::isdigit(static_cast<unsigned char>(rest[i])) != 0;
      MSHAPE_CHECK(digits, "device '", spec, "': expected cpu, cuda, cuda:N or auto");
      index = std::stoi(rest.substr(1));
    }
    MSHAPE_CHECK(cuda_available(), "device '", spec,
                 "': CUDA is not available (this LibTorch build or machine has no CUDA device; "
                 "use 'cpu' or 'auto')");
    int count = static_cast<int>(torch::cuda::device_count());
    MSHAPE_CHECK(index < count, "device '", spec, "': only ", count, " CUDA device(s)");
    spdlog::info("device: cuda:{}", index);
    return c10::Device(c10::kCUDA, static_cast<c10::DeviceIndex>(index));
  }
  fail("device '", spec, "': expected cpu, cuda, cuda:N or auto");
}

}  // namespace mshape
