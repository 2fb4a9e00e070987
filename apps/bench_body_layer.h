#pragma once
// Throughput of the body layer (bodies per second), forward without grad and
// forward+backward, full mesh and joints-only, over batch sizes and thread
// counts. Run by `bench body` (apps/bench_body.cpp); docs/performance.md.

#include <functional>
#include <string>
#include <vector>

#include "core/options.h"

namespace mshape::body {

struct BodyBenchOptions {
  std::string model_path;  // SMPL-format npz; "" = random SMPL-size model (6890 V, 13776 F)
  std::vector<int> batches = {1, 32, 256};
  std::vector<int> threads;       // empty = {1, all cores}
  std::string dtype = "float32";  // float32 | float64
  double min_time_s = 0.4;        // timed time per configuration (split in `repeats` samples)
  int repeats = 5;                // samples per configuration; the median is reported
  bool full = true;               // measure the full-mesh forward
  bool joints_only = true;        // measure forward_joints()
  bool backward = true;           // also measure forward+backward
  bool coco_joints = true;        // COCO-17 output (needs face ids or V = 6890)
  std::string device = "cpu";     // core/device.h; on CUDA each call ends with a synchronize

  void visit(OptionsVisitor& v) {
    v.field("model_path", model_path);
    v.field("batches", batches);
    v.field("threads", threads);
    v.field("dtype", dtype);
    v.field("min_time_s", min_time_s);
    v.field("repeats", repeats);
    v.field("full", full);
    v.field("joints_only", joints_only);
    v.field("backward", backward);
    v.field("coco_joints", coco_joints);
    v.field("device", device);
  }
  void check() const;
};

struct BodyBenchResult {
  std::string pass;  // "forward" (no grad) | "forward+backward"
  std::string mode;  // "full" | "joints"
  int batch = 0;
  int threads = 0;
  double bodies_per_s = 0;  // batch / median time per call
  double ms_per_call = 0;   // median
  std::string device = "cpu";
};

// Runs every configuration, calling `report` after each (for streaming
// output), and returns all results. Changes the process's thread counts
// (torch and OpenBLAS, see core/threads.h) and leaves the last one set.
std::vector<BodyBenchResult> run_body_benchmark(
    const BodyBenchOptions& options,
    const std::function<void(const BodyBenchResult&)>& report = nullptr);

}  // namespace mshape::body
