#pragma once
// The seam between "a model" and what uses its answers (the evaluators of
// pipeline/evaluate.h, the demo session, training validation): proxies in,
// per-image distributions out, and the body model those distributions are
// posed with.
//
// pipeline::Predictor (pipeline/predictor.h) is the trained network behind
// it. A test injects another, e.g. an oracle that returns the ground truth,
// and sees zero error come out of the whole evaluation
// (tests/pipeline/test_oracle_eval.cpp).
//
//   DistributionPredictor& p = ...;
//   Distributions d = p.predict_all(proxies);        // [N,18,R,R] -> N rows, CPU
//   at::Tensor v = p.tpose_vertices(d.shape_mean);  // [N,V,3] CPU, metres

#include <cstdint>
#include <string>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include "body/body_model.h"
#include "model/distributions.h"
#include "pipeline/model_file.h"

namespace mshape::pipeline {

using model::Distributions;

// What a report says about the model behind the predictions.
struct ModelSummary {
  std::string file;       // the file read ("" when not from a file)
  std::string kind;       // "model_file", "checkpoint", or e.g. "oracle"
  int encoder_width = 0;  // 0 when not a network
};

class DistributionPredictor {
 public:
  virtual ~DistributionPredictor() = default;

  // proxies: [N,18,H,W] float32 (any device), N >= 1 -> the N images'
  // distributions (model/distributions.h), CPU float32, in the order given.
  // Implementations split large N into batches themselves; callers pass
  // whatever they hold.
  virtual Distributions predict_all(const at::Tensor& proxies) = 0;

  // The model's contract: proxy encoding (resolution, heatmap σ, ...),
  // number of shape coefficients, training step.
  virtual const ModelInfo& info() const = 0;
  virtual ModelSummary summary() const = 0;

  // The (neutral) body model predictions are posed with, float32 on device().
  virtual body::BodyModel& body() = 0;
  virtual const c10::Device& device() const = 0;
  // Its file ("" when built from objects).
  virtual const std::string& body_model_path() const = 0;

  // Zero-pose vertices of betas [N,NB] (CPU or device) -> [N,V,3] CPU
  // float32, metres, computed with body() in batches of vertex_batch().
  at::Tensor tpose_vertices(const at::Tensor& betas);
  // Posed vertices: betas [N,NB], body_pose [N,69], global_orient [N,3] ->
  // [N,V,3] CPU float32, metres.
  at::Tensor posed_vertices(const at::Tensor& betas, const at::Tensor& body_pose,
                            const at::Tensor& global_orient);
  // Rows per body-model call in the two functions above.
  virtual int vertex_batch() const { return 32; }
};

}  // namespace mshape::pipeline
