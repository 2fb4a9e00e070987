#pragma once
// Wall-clock interval timer on std::chrono::steady_clock (monotonic), for
// timing stages and benchmarks:
//
//   mshape::Timer t;            // starts now
//   work();
//   double s = t.seconds();     // seconds since start (or the last reset())
//   t.reset();

#include <chrono>

namespace mshape {

class Timer {
 public:
  Timer() : start_(std::chrono::steady_clock::now()) {}
  void reset() { start_ = std::chrono::steady_clock::now(); }
  double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  double ms() const { return 1e3 * seconds(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace mshape
