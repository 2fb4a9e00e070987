#pragma once
// One evaluator per benchmark, in the spirit of detectron2's
// DatasetEvaluator: reset() / process(inputs, outputs) / summarize(), with
// one loop (run_evaluator) shared by all of them:
//
//   evaluator.reset();
//   while (auto in = evaluator.next_inputs())         // proxies of a chunk
//     evaluator.process(*in, predictor.predict_all(in->proxies));
//   return evaluator.summarize(report);              // tables, CSV, plots
//
// One difference from detectron2, on purpose: the evaluator also makes its
// inputs (next_inputs), because what the network sees is part of each
// benchmark's protocol (the synthetic set's stored clean/corrupted proxies,
// SSP-3D's silhouettes or the detector on its photos, 3DPW's rendered
// ground-truth silhouette) and shares the ground truth the scoring reads.
// The predictor stays outside: an oracle that returns the ground truth
// (tests/pipeline/test_oracle_eval.cpp) goes through the same loop.
//
// Evaluators: SyntheticEvaluator (pipeline/eval_synthetic.h),
// Ssp3dEvaluator (eval_ssp3d.h), Pw3dEvaluator (eval_pw3d.h); the report
// writer they share: pipeline/eval_report.h.

#include <cstdint>
#include <optional>
#include <vector>

#include <ATen/core/Tensor.h>

#include "pipeline/distribution_predictor.h"
#include "pipeline/eval_report.h"
#include "pipeline/evaluate.h"
#include "refine/refine.h"

namespace mshape::pipeline {

// One chunk of a benchmark's samples: rows [begin, begin + proxies.size(0))
// of variant `variant` (the synthetic set: 0 clean, 1 corrupted; 0 elsewhere).
struct EvalInputs {
  int variant = 0;
  int64_t begin = 0;
  at::Tensor proxies;  // [n,18,R,R] float32, CPU
  // With options.refine: each proxy's 2D evidence for the test-time
  // refinement (refine::Target, same order); empty otherwise.
  std::vector<refine::Target> targets;
  int64_t size() const { return proxies.defined() ? proxies.size(0) : 0; }
};

class DatasetEvaluator {
 public:
  virtual ~DatasetEvaluator() = default;
  // Forgets everything processed; the next next_inputs() starts from the first sample.
  virtual void reset() = 0;
  // The next chunk's proxies, or nullopt when every sample was given.
  virtual std::optional<EvalInputs> next_inputs() = 0;
  // Scores (or keeps, for summarize) the predictions of one chunk: `outputs`
  // holds inputs.size() rows in the order of the proxies.
  virtual void process(const EvalInputs& inputs, const Distributions& outputs) = 0;
  // Groups, tables and figures of everything processed: appends to
  // report.md(), writes the benchmark's CSV files and plots into the report's
  // folder, and returns results.json's content (without "paper", added by
  // run_evaluation) and the markdown.
  virtual EvalResult summarize(EvalReport& report) = 0;
};

// The shared loop above.
EvalResult run_evaluator(DatasetEvaluator& evaluator, DistributionPredictor& predictor,
                         EvalReport& report);

}  // namespace mshape::pipeline
