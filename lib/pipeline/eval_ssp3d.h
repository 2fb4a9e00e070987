#pragma once
// SSP-3D's evaluator (evaluate.h "ssp3d"; paper Tables 2 and 4,
// supplementary Table 6): every image predicted from the dataset's
// silhouettes and joints or the detector's proxies, scored alone (PVE-T-SC of
// the shape, PVE-PA of the posed mesh), then grouped per subject into groups
// of at most N images (seeded shuffles), combined by PC and by Mean, each
// image scored with its group's shape.
//
// Outputs: results.md / results.json tables, per_sample.csv, groups.csv,
// sorted_errors.png.

#include <memory>
#include <optional>
#include <vector>

#include "core/progress.h"
#include "data/ssp3d.h"
#include "pipeline/eval_common.h"
#include "pipeline/evaluator.h"

namespace mshape::pipeline {

class Ssp3dEvaluator : public DatasetEvaluator {
 public:
  // Loads the dataset at options.data_root, the ground-truth body models and
  // (proxies = detector) the front end.
  explicit Ssp3dEvaluator(const EvalContext& context);
  ~Ssp3dEvaluator() override;

  void reset() override;
  std::optional<EvalInputs> next_inputs() override;
  void process(const EvalInputs& inputs, const Distributions& outputs) override;
  EvalResult summarize(EvalReport& report) override;

 private:
  EvalContext c_;
  data::Ssp3dDataset d_;
  int64_t N_ = 0;
  int NB_ = 0;
  encoding::ProxyEncoding encoding_;
  encoding::ProxyInputOptions input_;
  std::unique_ptr<GroundTruthBodies> gt_;
  std::optional<DetectorProxies> det_;
  RefinementLog refined_;  // with options.refine
  // Progress and what process() kept.
  int64_t next_ = 0;
  std::unique_ptr<ProgressBar> bar_;
  std::vector<at::Tensor> means_, vars_, gt_tpose_;  // per chunk: [n,NB], [n,NB], [n,V,3]
  std::vector<double> single_, pve_pa_;              // per image, mm
};

}  // namespace mshape::pipeline
