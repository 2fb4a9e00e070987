#pragma once
// Timing of the embedded detectors (docs/detectors.md, `bench proxy`):
// milliseconds per image for each graph alone (MoveNet Thunder, Lightning,
// selfie segmentation) and for the whole embedded front end (both MoveNet
// passes + segmentation + person selection + proxy) with each MoveNet.

#include <string>
#include <vector>

namespace mshape::proxy {

struct DetectorBenchOptions {
  std::string models_dir = "data/models/detectors";
  // A photo with a person for the front-end rows ("" = the graphs only).
  std::string image = "tests/fixtures/tfjs/input_2.png";
  int warmup = 2;    // untimed runs first
  int repeats = 10;  // timed runs
};

struct DetectorTiming {
  std::string name;      // "thunder", "lightning", "selfie", "front_end_thunder", ...
  double median_ms = 0;  // wall clock
  double min_ms = 0;
  double cpu_ms = 0;  // process CPU time per run (all threads), mean
};

// Runs on the current torch thread count (set it first, e.g. set_num_threads(2)).
std::vector<DetectorTiming> bench_detectors(const DetectorBenchOptions& options);

}  // namespace mshape::proxy
