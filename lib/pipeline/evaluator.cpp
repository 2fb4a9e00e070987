#include "pipeline/evaluator.h"

#include "core/error.h"

namespace mshape::pipeline {

EvalResult run_evaluator(DatasetEvaluator& evaluator, DistributionPredictor& predictor,
                         EvalReport& report) {
  evaluator.reset();
  while (auto inputs = evaluator.next_inputs()) {
    const Distributions outputs = predictor.predict_all(inputs->proxies);
    MSHAPE_CHECK(outputs.size() == inputs->size(), "evaluation: the predictor returned ",
                 outputs.size(), " rows for ", inputs->size(), " proxies");
    evaluator.process(*inputs, outputs);
  }
  return evaluator.summarize(report);
}

}  // namespace mshape::pipeline
