// The dispatcher behind `eval`: options, the run's folder and log, the
// predictor, the SMPL guard; then the benchmark's evaluator
// (pipeline/evaluator.h) through the shared loop and the report writer.

#include "pipeline/evaluate.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <memory>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/config.h"
#include "pipeline/eval_common.h"
#include "pipeline/eval_pw3d.h"
#include "pipeline/eval_report.h"
#include "pipeline/eval_ssp3d.h"
#include "pipeline/eval_synthetic.h"
#include "pipeline/evaluator.h"

namespace mshape::pipeline {

void Ssp3dEvalOptions::check() const {
  MSHAPE_CHECK(!group_sizes.empty(), "group_sizes: at least one group size");
  for (int g : group_sizes) MSHAPE_CHECK(g >= 1, "group_sizes: sizes must be >= 1, got ", g);
  MSHAPE_CHECK(num_shuffles >= 1, "num_shuffles must be >= 1, got ", num_shuffles);
  MSHAPE_CHECK(bbox_scale > 0, "bbox_scale must be > 0, got ", bbox_scale);
}

void Pw3dEvalOptions::check() const {
  MSHAPE_CHECK(joints2d != data::Pw3dJoints2d::kNone,
               "joints2d: expected auto, part or openpose, got none");
  MSHAPE_CHECK(focal_length > 0, "focal_length must be > 0, got ", focal_length);
}

void EvalOptions::check() const {
  MSHAPE_CHECK(dataset == EvalDataset::kSynthetic || !data_root.empty(), "data_root: the ",
               enum_name(dataset), " folder is required (--data-root DIR)");
  MSHAPE_CHECK(detector_context >= 1.0 && detector_context <= 10.0,
               "detector_context must be in [1,10], got ", detector_context);
  MSHAPE_CHECK(max_samples >= 0, "max_samples must be >= 0, got ", max_samples);
  refinement.check();
  MSHAPE_CHECK(refine_focal_scale > 0 && std::isfinite(refine_focal_scale),
               "refine_focal_scale must be > 0 (1: the true focal length), got ",
               refine_focal_scale);
  MSHAPE_CHECK(calibration_varied_std >= 0 && std::isfinite(calibration_varied_std),
               "calibration_varied_std must be finite and >= 0 (0: no split), got ",
               calibration_varied_std);
  for (double l : calibration_levels)
    MSHAPE_CHECK(l > 0 && l < 1, "calibration_levels: each level must be in (0,1), got ", l);
}

namespace {

// Checks the options, makes out_dir with its log and resolved config, and
// applies options.runtime; returns the device.
c10::Device start_run(const EvalOptions& options, const std::string& out_dir) {
  options.check();
  make_dirs(out_dir);
  add_log_file(out_dir + "/log.txt");
  EvalOptions resolved = options;
  io::write_resolved_config(out_dir, resolved);
  return apply_runtime(options.runtime);
}

std::unique_ptr<DatasetEvaluator> make_evaluator(const EvalContext& c) {
  switch (c.options.dataset) {
    case EvalDataset::kSynthetic:
      return std::make_unique<SyntheticEvaluator>(c);
    case EvalDataset::kSsp3d:
      return std::make_unique<Ssp3dEvaluator>(c);
    case EvalDataset::k3dpw:
      return std::make_unique<Pw3dEvaluator>(c);
  }
  fail("eval: unknown dataset");
}

EvalResult evaluate(const EvalOptions& options, const std::string& out_dir,
                    const c10::Device& device, DistributionPredictor& predictor) {
  auto& body = predictor.body();
  // SSP-3D and 3DPW labels are SMPL parameters: scoring them with another body
  // model's vertices gives numbers that mean nothing.
  constexpr int64_t kSmplVertices = 6890;
  if (options.dataset != EvalDataset::kSynthetic && body->num_vertices() != kSmplVertices &&
      !options.allow_body_model_mismatch)
    fail(predictor.body_model_path(), ": the network's body model has ", body->num_vertices(),
         " vertices, but ", enum_name(options.dataset),
         " labels are SMPL parameters (6890 vertices): evaluate a network trained on SMPL "
         "(train --set body_model=<SMPL neutral npz>, docs/body_models.md) and pass "
         "body_model_male/body_model_female for gendered ground truth, or --set "
         "allow_body_model_mismatch=true to score anyway (the figures then mean nothing)");
  spdlog::info("eval: {} from {} into {}", enum_name(options.dataset),
               options.data_root.empty() ? std::string(kDefaultSyntheticRoot) : options.data_root,
               out_dir);
  const EvalContext context{options, predictor, device};
  auto evaluator = make_evaluator(context);
  EvalReport report(out_dir);
  EvalResult r = run_evaluator(*evaluator, predictor, report);
  r.out_dir = out_dir;
  r.results["paper"] = paper_figures_json(enum_name(options.dataset));
  report.save(r.results);
  spdlog::info("eval: wrote {}/results.md", out_dir);
  return r;
}

}  // namespace

EvalResult run_evaluation(const EvalOptions& options, const std::string& out_dir) {
  const c10::Device device = start_run(options, out_dir);
  auto predictor = Predictor::from_checkpoint(options.checkpoint, options.body_model, device,
                                              options.predictor);
  return evaluate(options, out_dir, device, *predictor);
}

EvalResult run_evaluation(const EvalOptions& options, const std::string& out_dir,
                          DistributionPredictor& predictor) {
  const c10::Device device = start_run(options, out_dir);
  return evaluate(options, out_dir, device, predictor);
}

}  // namespace mshape::pipeline
