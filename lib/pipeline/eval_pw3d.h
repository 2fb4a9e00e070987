#pragma once
// 3DPW's evaluator (evaluate.h "3dpw"; paper Table 5, supplementary Table
// 6): every sample predicted from the detector's proxies or from the
// ground-truth mesh's silhouette (rendered with a camera fitted to the
// dataset's 2D joints, geometry/fit_translation.h) and heatmaps of those
// joints, posed, and scored by 14-joint MPJPE-SC and MPJPE-PA (H36M
// regressor).
//
// Outputs: results.md / results.json tables, per_sample.csv, sorted_errors.png.

#include <memory>
#include <optional>
#include <vector>

#include "core/progress.h"
#include "data/pw3d.h"
#include "pipeline/eval_common.h"
#include "pipeline/evaluator.h"

namespace mshape::pipeline {

class Pw3dEvaluator : public DatasetEvaluator {
 public:
  // Loads the regressor, the npz (and, for proxies = detector, checks every
  // image), the ground-truth body models and the front end.
  explicit Pw3dEvaluator(const EvalContext& context);
  ~Pw3dEvaluator() override;

  void reset() override;
  std::optional<EvalInputs> next_inputs() override;
  void process(const EvalInputs& inputs, const Distributions& outputs) override;
  EvalResult summarize(EvalReport& report) override;

 private:
  // The dataset proxies of rows [i, i+n) from their ground-truth meshes vt.
  std::vector<encoding::Proxy> rendered_proxies(int64_t i, int64_t n, const at::Tensor& vt,
                                                const std::vector<char>& genders);

  EvalContext c_;
  at::Tensor regressor_;  // [17,V] float32
  data::Pw3dDataset d_;
  int64_t N_ = 0;
  int NB_ = 0, R_ = 0;
  encoding::ProxyEncoding encoding_;
  encoding::ProxyInputOptions input_;
  std::unique_ptr<GroundTruthBodies> gt_;
  std::optional<DetectorProxies> det_;
  RefinementLog refined_;  // with options.refine
  // Progress; the ground-truth meshes of the chunk last given (process scores them).
  int64_t next_ = 0;
  std::unique_ptr<ProgressBar> bar_;
  at::Tensor pending_vt_;
  std::vector<double> e_sc_, e_pa_;  // per sample, mm
};

}  // namespace mshape::pipeline
