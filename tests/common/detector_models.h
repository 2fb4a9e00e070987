#pragma once
// Where the detector models are (scripts/fetch_models.sh), for the tests that
// run the embedded detectors.
//
// Strictness: under CI (CI=true, as .ci/run's environment sets it) a missing
// model FAILS the test, so a green CI always means the detector code ran;
// locally the test is skipped with a loud warning naming the missing file and
// the command that fetches it.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

namespace mshape::test {

inline bool running_under_ci() {
  const char* ci = std::getenv("CI");
  return ci && (std::strcmp(ci, "true") == 0 || std::strcmp(ci, "1") == 0);
}

// data/models/detectors (or $MSHAPE_DETECTOR_MODELS) when every model file is
// there. Otherwise: under CI, FAIL (the test stops); locally, "" after a WARN
// (the caller returns).
inline std::string models_dir() {
  const char* env = std::getenv("MSHAPE_DETECTOR_MODELS");
  const std::string dir =
      env && *env ? env : std::string(MSHAPE_SOURCE_DIR) + "/data/models/detectors";
  for (const char* f : {"movenet-thunder.json", "movenet-thunder.bin", "movenet-lightning.json",
                        "movenet-lightning.bin", "selfie.json", "selfie.bin",
                        "blazepose-full.json", "blazepose-full.bin"})
    if (!std::filesystem::exists(dir + "/" + f)) {
      const std::string msg = dir + "/" + f +
                              " is missing: run `bash scripts/fetch_models.sh` (docs/detectors.md)";
      if (running_under_ci()) FAIL("CI=true and a detector model is missing: " << msg);
      WARN("SKIPPED (detector test, not run): " << msg);
      return "";
    }
  return dir;
}

}  // namespace mshape::test
