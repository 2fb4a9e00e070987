#pragma once
// A named temporary folder per test process (header-only, torch-free), for fixtures that
// outlive one TEST_CASE: <tmp>/<prefix>_<name>_<pid>, emptied and created on each call.
// Per process because ctest runs the test cases of one executable in parallel processes,
// each building its own fixture. (For a folder that goes with its scope: TempDir.)

#include <unistd.h>

#include <filesystem>
#include <string>

namespace mshape::test {

inline std::filesystem::path process_temp_dir(const std::string& prefix, const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() /
                 (prefix + "_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

}  // namespace mshape::test
