#pragma once
// The synthetic set's evaluator (evaluate.h "synthetic"; paper Table 1 plus
// pose, calibration and per-component figures): every image of the set,
// clean then corrupted, predicted (and refined with options.refine), then
// grouped by body into singles, quadruplets and the two kinds of pairs,
// combined by PC and by Mean, and scored by PVE-T-SC against the set's β.
//
// Outputs: results.md / results.json tables, per_sample.csv (per image; with
// refine, also each image's refinement status and 2D joint RMSE before and
// after, crop-side fractions), groups.csv (per group), sorted_errors.png,
// reliability.png.

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/progress.h"
#include "io/json_file.h"
#include "pipeline/eval_common.h"
#include "pipeline/evaluator.h"
#include "pipeline/synthetic_set.h"
#include "refine/refine.h"

namespace mshape::pipeline {

class SyntheticEvaluator : public DatasetEvaluator {
 public:
  // Loads the set at options.data_root (kDefaultSyntheticRoot when empty),
  // writing it first when it is not there; checks it against the predictor's
  // body model and β count.
  explicit SyntheticEvaluator(const EvalContext& context);
  ~SyntheticEvaluator() override;

  void reset() override;
  std::optional<EvalInputs> next_inputs() override;
  // Refines each image against its own proxy first when options.refine.
  void process(const EvalInputs& inputs, const Distributions& outputs) override;
  EvalResult summarize(EvalReport& report) override;

  // What summarize() computes for one variant (clean or corrupted).
  struct Scores;

 private:
  Scores score_variant(int variant, const Distributions& d, const std::vector<double>& mean_shape);
  std::vector<double> mean_shape_errors();
  static void beyond_paper_tables(const std::vector<Scores>& scores, std::string& md,
                                  nlohmann::json& pose_rows, nlohmann::json& coverage_rows,
                                  nlohmann::json& component_rows,
                                  std::vector<io::PlotSeries>& rel_series);

  EvalContext c_;
  std::string root_;
  SyntheticSet set_;
  int NB_ = 0;
  int64_t M_ = 0, N_ = 0;  // bodies, images
  encoding::ProxyEncoding encoding_;
  // Progress of the pass through the set.
  int variant_ = 0;
  int64_t next_ = 0;
  std::unique_ptr<ProgressBar> bar_;
  std::vector<Distributions> parts_[2];
  RefinementLog refined_[2];  // per variant (with refine)
};

}  // namespace mshape::pipeline
