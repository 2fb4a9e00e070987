#include <catch2/catch.hpp>

#include <vector>

#include "core/device.h"
#include "core/error.h"
#include "core/memory.h"
#include "core/runtime.h"
#include "core/threads.h"

TEST_CASE("set_num_threads: explicit count, all cores, repeated calls") {
  CHECK(mshape::hardware_threads() >= 1);
  CHECK(mshape::set_num_threads(1) == 1);
  CHECK(mshape::num_threads() == 1);
  CHECK(mshape::set_num_threads(0) == mshape::hardware_threads());
  CHECK(mshape::set_num_threads(2, 0) == 2);  // second call: inter-op guard holds
  mshape::set_num_threads(1);
}

TEST_CASE("resolve_device") {
  CHECK(mshape::resolve_device("cpu") == c10::Device(c10::kCPU));
  c10::Device a = mshape::resolve_device("auto");
  CHECK(a == (mshape::cuda_available() ? c10::Device(c10::kCUDA, 0) : c10::Device(c10::kCPU)));
  CHECK_THROWS_WITH(mshape::resolve_device("gpu"),
                    "device 'gpu': expected cpu, cuda, cuda:N or auto");
  CHECK_THROWS_WITH(mshape::resolve_device("cuda:x"),
                    "device 'cuda:x': expected cpu, cuda, cuda:N or auto");
  if (!mshape::cuda_available()) {
    CHECK_THROWS_WITH(mshape::resolve_device("cuda"),
                      Catch::StartsWith("device 'cuda': CUDA is not available"));
    CHECK_THROWS_WITH(mshape::resolve_device("cuda:1"),
                      Catch::StartsWith("device 'cuda:1': CUDA is not available"));
  } else {
    CHECK(mshape::resolve_device("cuda") == c10::Device(c10::kCUDA, 0));
    CHECK_THROWS_WITH(mshape::resolve_device("cuda:99"), Catch::Contains("CUDA device(s)"));
  }
}

TEST_CASE("RuntimeOptions check and apply") {
  mshape::RuntimeOptions o;
  CHECK_NOTHROW(o.check());
  o.threads = -1;
  CHECK_THROWS_WITH(o.check(), Catch::StartsWith("threads must be >= 0"));
  o.threads = 1;
  o.device = "tpu";
  CHECK_THROWS_WITH(o.check(), "device must be cpu, cuda, cuda:N or auto, got 'tpu'");
  o.device = "cuda:3";
  CHECK_NOTHROW(o.check());  // availability is checked when applied
  o.device = "cpu";
  o.log_level = "chatty";
  CHECK_THROWS_WITH(o.check(), Catch::StartsWith("unknown log level 'chatty'"));
  o.log_level = "info";
  CHECK(mshape::apply_runtime(o) == c10::Device(c10::kCPU));
  CHECK(mshape::num_threads() == 1);
}

TEST_CASE("keep_freed_memory applies the heap policy on glibc and memory still works",
          "[core]") {
#if defined(__GLIBC__)
  CHECK(mshape::keep_freed_memory());
#endif
  // Large blocks now come from the heap: allocate, touch, free and reuse.
  for (int i = 0; i < 3; ++i) {
    std::vector<float> big(size_t(16) << 20, float(i));
    CHECK(big.back() == float(i));
  }
  mshape::RuntimeOptions o;
  CHECK(o.keep_freed_memory);
}
