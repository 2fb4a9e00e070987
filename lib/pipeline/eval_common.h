#pragma once
// What the benchmark evaluators (pipeline/evaluator.h) share besides the
// report writer: the run's context, the ground-truth body models, the
// detector protocol's proxies, and the lines every report opens with.
// Internal to lib/pipeline (used by eval_*.cpp and evaluate.cpp).

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include "body/body_model.h"
#include "encoding/proxy.h"
#include "io/json_file.h"
#include "pipeline/distribution_predictor.h"
#include "pipeline/evaluate.h"
#include "proxy/front_end.h"
#include "refine/refine.h"

namespace mshape::pipeline {

// Samples per error chunk (bounds the memory of [n,V,3] vertex batches).
constexpr int64_t kErrorChunk = 256;

// Proxies per prepare/predict chunk: at most ~256 MB of float32 proxies, 16..256.
int64_t proxy_chunk(int resolution);

// What every evaluator of one run reads.
struct EvalContext {
  const EvalOptions& options;
  DistributionPredictor& predictor;
  c10::Device device;  // where the body models run (options.runtime)
};

// A body model file with `num_betas` coefficients; `key` names the option
// in the one-line error for a missing file.
body::BodyModel load_body(const std::string& path, int num_betas, const char* key);

// kGendered or kNeutral: what gender = auto | neutral | gendered means for
// these options (auto: gendered when both gendered files are given).
GroundTruthGender ground_truth_gender(const EvalOptions& o);

// Ground-truth body models by gender ('n' neutral, 'm', 'f'): the neutral
// model alone, or the male and female ones (evaluate.h "Ground truth").
class GroundTruthBodies {
 public:
  GroundTruthBodies(const EvalOptions& o, const std::string& neutral_path, int num_betas,
                    const c10::Device& device);
  body::BodyModel& model(char gender);
  int64_t num_vertices();
  // Zero-pose vertices of betas [n,NB], each row with its gender's model -> [n,V,3] CPU.
  at::Tensor tpose(const at::Tensor& betas, const std::vector<char>& genders);
  // Posed vertices of betas [n,NB] and pose72 [n,72] (global orientation
  // first) -> [n,V,3] CPU.
  at::Tensor posed(const at::Tensor& betas, const at::Tensor& pose72,
                   const std::vector<char>& genders);

 private:
  void add(char g, const std::string& path, int num_betas, const char* key);
  template <class F>
  at::Tensor by_gender(const std::vector<char>& genders, int64_t n, F&& fn);
  bool gendered_;
  c10::Device device_;
  std::map<char, body::BodyModel> models_;
};

// proxies = detector: the front end on the dataset's photos (evaluate.h).
class DetectorProxies {
 public:
  DetectorProxies(const EvalOptions& o, const ModelInfo& info);
  // The proxy of the person in `image_path` whose tight square box of side
  // `tight_side` is centred at (cx, cy) (photo pixels). The front end sees only
  // the square of side tight_side x detector_context around it, so it selects
  // that person among several; that square is cut at the photo's own
  // resolution (zero outside the photo), capped at 1024 px a side.
  // The files front end reads keypoints and masks given in the photo's own
  // pixels, one person per image: it gets the whole photo.
  // No person found: an all-zero proxy, and the message in failures().
  encoding::Proxy make(const std::string& image_path, double cx, double cy, double tight_side);
  const std::vector<std::string>& failures() const { return failures_; }
  std::string describe() const { return front_end_->describe(); }

 private:
  double context_;
  bool crop_to_box_;
  encoding::ProxyEncoding encoding_;
  std::unique_ptr<proxy::ProxyFrontEnd> front_end_;
  std::vector<std::string> failures_;
};

// With options.refine: each image of a chunk refined as its own group
// (refine/refine.h, options.refinement) before it is scored, and what
// refinement did to every image of the run, in the dataset's order.
class RefinementLog {
 public:
  // Refines the rows of `p` against `targets` (one per row, same order),
  // logs the reports and time, and returns the refined distributions.
  Distributions refine_each(const EvalContext& c, const Distributions& p,
                            const std::vector<refine::Target>& targets);
  // The real datasets' evidence: each proxy's kept joints and silhouette
  // (refine::target_from_proxy, as in the demo), one target per proxy.
  static std::vector<refine::Target> front_end_targets(const std::vector<encoding::Proxy>& proxies);
  void clear();
  // results.json: {"status_counts": {status: n}, "seconds", "seconds_per_image"},
  // and "camera": camera unless it is empty.
  nlohmann::json json(const std::string& camera = "") const;
  // per_sample.csv: appends the columns refinement adds, and one image's cells.
  static void add_csv_columns(std::vector<std::string>& columns);
  void add_csv_cells(std::vector<std::string>& row, size_t image) const;
  // The report's line: "Every prediction refined ... against <evidence> ...,
  // <camera>."
  static std::string md(const std::string& evidence, const std::string& camera);

 private:
  std::vector<refine::ImageReport> reports_;
  double seconds_ = 0;
};

// The real datasets' refinement: the demo's evidence and camera (their
// cameras are not used; see docs/refinement.md "A known camera").
inline constexpr const char* kFrontEndEvidence =
    "its proxy's kept joints (weighted by their confidence) and silhouette, as in the demo";
inline constexpr const char* kWeakCamera = "through the weak-perspective camera";
// results.json "refinement.camera" of a refinement through the weak-perspective
// camera (the synthetic set's known-camera alternative writes "known").
inline constexpr const char* kWeakCameraKey = "weak_perspective";

// results.json "protocol": the input protocol (det: null for proxies = dataset).
nlohmann::json protocol_json(const EvalOptions& o, const DetectorProxies* det);
// results.json "model" and the report's "Model: ..." line.
nlohmann::json model_json(const EvalContext& c);
std::string model_md(const EvalContext& c);

}  // namespace mshape::pipeline
