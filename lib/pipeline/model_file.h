#pragma once
// Trained-model files: one self-describing file holding the network's
// weights, its architecture (model::NetworkOptions) and what its inputs must
// look like (ModelInfo: the proxy encoding, ...), so eval and the
// demo need nothing but the file.
//
// Format (a LibTorch serialize archive, i.e. a zip file, version 1):
//   format         uint8 bytes "mshape-model-v1"
//   network_yaml   uint8 bytes: resolved YAML of model::NetworkOptions
//   info_yaml      uint8 bytes: resolved YAML of ModelInfo
//   weights/<name> one tensor per parameter and buffer of the network
//                  (named_parameters() / named_buffers() names); floating
//                  tensors are float32, or float16 when saved with fp16 = true
//                  (converted back to float32 at load; integer buffers as is).
//
// load_model_file() also accepts the trainer's outputs (pipeline/trainer.h):
//   <run>/checkpoints/step_XXXXXXXX.pt   architecture from <run>/config.yaml
//                                       (io::load_config into TrainOptions)
//   <run>                                a run folder: checkpoints/latest
// Errors are one line and name the file: missing file, "not a model file or
// training checkpoint", a config.yaml that cannot be found or read, and
// parameter shape mismatches (which tensor, file shape vs network shape).

#include <cstdint>
#include <string>
#include <vector>

#include <c10/core/Device.h>

#include "core/options.h"
#include "encoding/encoding.h"
#include "model/head.h"

namespace mshape::pipeline {

struct TrainOptions;

constexpr const char* kModelFileFormat = "mshape-model-v1";

// What the network expects and where it came from.
// The committed default checkpoint (docs/training.md), relative to the
// repository root: the default of every app that loads a model.
constexpr const char* kDefaultCheckpoint = "data/checkpoints/default.pt";

struct ModelInfo {
  // The proxy encoding the network was trained on (encoding/encoding.h: the
  // training config's synth.resolution, heatmap_sigma, heatmap_truncate and
  // supersample), stored flattened under those keys. Every consumer (demo,
  // eval, training validation) builds its proxies with this, so they cannot
  // drift from the model file.
  encoding::ProxyEncoding encoding;
  int num_betas = 10;
  std::string body_model;   // body model file the network was trained with
  int64_t step = 0;         // training step of the weights
  std::string source;       // checkpoint the weights came from
  std::string config_hash;  // io::config_hash of the training config ("" if unknown)
  // The β prior of the training data, β ~ N(0, shape_prior_var·I) (the training
  // config's synth.shape_var), for model::combine_product_with_prior. A model
  // file written before this key gets the default, which every config of this
  // project trained with.
  double shape_prior_var = 2.25;
  void visit(OptionsVisitor& v) {
    encoding.visit(v);
    v.field("num_betas", num_betas);
    v.field("body_model", body_model);
    v.field("step", step);
    v.field("source", source);
    v.field("config_hash", config_hash);
    v.field("shape_prior_var", shape_prior_var);
  }
  void check() const;
};

// The info a network trained with `options` needs (resolution, σ, supersampling, β count,
// body model).
ModelInfo model_info_from_training(const TrainOptions& options);

struct LoadedModel {
  model::DistributionNetwork net{nullptr};  // eval mode, float32, on the requested device
  model::NetworkOptions network;
  ModelInfo info;
  std::string path;  // the file read (a run folder resolves to its latest checkpoint)
  std::string kind;  // "model_file" or "checkpoint"
};

// Writes the model file atomically (core/fs.h). fp16 stores floating tensors
// as float16 (about half the size: ~23 MB for the width-64 ResNet-18).
// Checks that info.num_betas matches the network's head.
void save_model_file(const std::string& path, model::DistributionNetwork& net,
                     const model::NetworkOptions& network, const ModelInfo& info,
                     bool fp16 = false);

// A model file, a training checkpoint or a run folder (see above).
LoadedModel load_model_file(const std::string& path, const c10::Device& device);

// The mean of several trained models' weights (checkpoint averaging, as in
// Polyak averaging and "model soups"): every floating parameter and buffer is
// the equal-weight mean over `models`, so a network fine-tuned in blocks can be
// averaged across the blocks' ends. Batch-norm running statistics are averaged
// like the weights (not re-estimated on data, as SWA would). Integer buffers
// (num_batches_tracked) are the first model's.
//   models  at least one, all with the same network options (resolved YAML) and
//           the same ModelInfo apart from step, source and config_hash; the
//           first file that differs is named in a one-line error.
// Returns models[0] with the averaged weights in its net (eval mode, on its
// device); info.source lists every input path ("mean of A, B"), info.step is
// the largest step. A single model is returned unchanged.
LoadedModel average_models(std::vector<LoadedModel> models);

// A run folder -> the checkpoint named by <run>/checkpoints/latest; any other
// path is returned unchanged. Throws if the folder has no pointer.
std::string resolve_model_path(const std::string& path);

}  // namespace mshape::pipeline
