#include "core/app.h"

#include <c10/util/Exception.h>
#include <spdlog/spdlog.h>

#include <exception>

namespace mshape {

int run_guarded(const std::function<int()>& body) {
  try {
    return body();
  } catch (const c10::Error& e) {
    // Torch's own checks: one line, without the C++ backtrace.
    spdlog::error("{}", e.what_without_backtrace());
    return 1;
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 1;
  }
}

}  // namespace mshape
