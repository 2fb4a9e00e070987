#pragma once
// Where the detector models are (scripts/fetch_models.sh); tests that need
// them skip with a message when they are absent.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace mshape::test {

// data/models/detectors (or $MSHAPE_DETECTOR_MODELS), or "" after a WARN.
inline std::string models_dir() {
  const char* env = std::getenv("MSHAPE_DETECTOR_MODELS");
  const std::string dir =
      env && *env ? env : std::string(MSHAPE_SOURCE_DIR) + "/data/models/detectors";
  for (const char* f : {"movenet-thunder.json", "movenet-lightning.json", "selfie.json"})
    if (!std::filesystem::exists(dir + "/" + f)) {
      WARN("skipped: " << dir << "/" << f << " is missing (run scripts/fetch_models.sh)");
      return "";
    }
  return dir;
}

}  // namespace mshape::test
