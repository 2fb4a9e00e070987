#include "pipeline/predictor.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"
#include <torch/nn/functional/upsampling.h>

#include <filesystem>

#include "body/default_model.h"
#include "core/error.h"
#include "geometry/rotation.h"

namespace mshape::pipeline {

void PredictorOptions::check() const {
  MSHAPE_CHECK(batch_size >= 1, "batch_size must be >= 1, got ", batch_size);
}

Predictor::Predictor(LoadedModel model, body::BodyModel body, const c10::Device& device,
                     PredictorOptions options)
    : model_(std::move(model)), body_(std::move(body)), device_(device), options_(options) {
  options_.check();
  MSHAPE_CHECK(!model_.net.is_empty(), "Predictor: no network");
  MSHAPE_CHECK(body_->num_betas() == model_.info.num_betas, "Predictor: the body model has ",
               body_->num_betas(), " betas but the network predicts ", model_.info.num_betas);
  model_.net->to(device_);
  model_.net->eval();
  body_->to(device_, torch::kFloat);
}

std::unique_ptr<Predictor> Predictor::from_checkpoint(const std::string& checkpoint,
                                                     const std::string& body_model,
                                                     const c10::Device& device,
                                                     PredictorOptions options) {
  std::error_code ec;
  MSHAPE_CHECK(std::filesystem::exists(checkpoint, ec), checkpoint,
               ": model not found (pass --checkpoint FILE: a model file from export_model, a "
               "training checkpoint or a run folder; the default is ",
               kDefaultCheckpoint, ")");
  LoadedModel model = load_model_file(checkpoint, device);
  std::string path = body_model;
  if (path.empty()) {
    const std::string& trained = model.info.body_model;
    if (!trained.empty() && std::filesystem::exists(trained, ec)) {
      path = trained;
    } else {
      path = body::kDefaultBodyModelPath;
      if (!trained.empty() && trained != path)
        spdlog::warn("{}: trained with body model {}, which is not here; using {}", checkpoint,
                     trained, path);
    }
  }
  MSHAPE_CHECK(std::filesystem::exists(path, ec), path,
               ": body model not found (bash scripts/setup.sh builds the open body model; SMPL "
               "files are converted by scripts/, see docs/body_models.md)");
  body::BodyModelOptions bo;
  bo.model_path = path;
  bo.num_betas = model.info.num_betas;
  auto p = std::make_unique<Predictor>(std::move(model), body::BodyModel(bo), device, options);
  p->body_model_path_ = path;
  return p;
}

at::Tensor Predictor::prepare(const at::Tensor& proxies) const {
  const int64_t C = model_.network.encoder.in_channels;
  TORCH_CHECK(proxies.dim() == 4 && proxies.size(1) == C && proxies.size(0) >= 1,
              "Predictor: proxies must be [N,", C, ",H,W] with N >= 1, got ", proxies.sizes());
  TORCH_CHECK(proxies.scalar_type() == torch::kFloat, "Predictor: proxies must be float32, got ",
              proxies.scalar_type());
  const int64_t R = model_.info.encoding.resolution;
  if (proxies.size(2) == R && proxies.size(3) == R) return proxies;
  MSHAPE_CHECK(options_.resize == Resize::kBilinear, "Predictor: proxies are ", proxies.size(2), "x",
               proxies.size(3), " but the model expects ", R, "x", R,
               " (set predictor.resize=bilinear to resample them)");
  namespace F = torch::nn::functional;
  const bool shrink = proxies.size(2) > R || proxies.size(3) > R;
  auto out = F::interpolate(proxies, F::InterpolateFuncOptions()
                                         .size(std::vector<int64_t>{R, R})
                                         .mode(torch::kBilinear)
                                         .align_corners(false)
                                         .antialias(shrink));
  if (model_.info.encoding.supersample == 1)
    out.select(1, 0).copy_((out.select(1, 0) >= 0.5).to(out.scalar_type()));
  return out;
}

model::Prediction Predictor::predict(const at::Tensor& proxies_in) {
  const at::Tensor proxies = prepare(proxies_in);
  torch::NoGradGuard no_grad;
  std::vector<model::Prediction> parts;
  const int64_t n = proxies.size(0);
  for (int64_t i = 0; i < n; i += options_.batch_size) {
    const int64_t e = std::min(n, i + options_.batch_size);
    parts.push_back(model_.net->forward(proxies.slice(0, i, e).to(device_)));
  }
  auto cat = [&](torch::Tensor model::Prediction::*field) {
    std::vector<torch::Tensor> ts;
    for (auto& p : parts) ts.push_back((p.*field).to(torch::kCPU));
    return torch::cat(ts, 0);
  };
  model::Prediction out;
  out.pose_mean = cat(&model::Prediction::pose_mean);
  out.pose_log_var = cat(&model::Prediction::pose_log_var);
  out.shape_mean = cat(&model::Prediction::shape_mean);
  out.shape_log_var = cat(&model::Prediction::shape_log_var);
  out.global_rotmat = cat(&model::Prediction::global_rotmat);
  out.global_raw = cat(&model::Prediction::global_raw);
  out.cam = cat(&model::Prediction::cam);
  return out;
}

Distributions Predictor::distributions(const model::Prediction& p) {
  Distributions d;
  d.shape_mean = p.shape_mean.to(torch::kCPU);
  d.shape_var = p.shape_var().to(torch::kCPU);
  d.pose_mean = p.pose_mean.to(torch::kCPU);
  d.pose_var = p.pose_var().to(torch::kCPU);
  d.global_orient = p.global_orient().to(torch::kCPU);
  d.cam = p.cam.to(torch::kCPU);
  return d;
}

Distributions Predictor::predict_all(const at::Tensor& proxies) {
  return distributions(predict(proxies));
}

ModelSummary Predictor::summary() const {
  return {model_.path, model_.kind, model_.network.encoder.width};
}

at::Tensor camera_frame_orient(const at::Tensor& global_orient_body) {
  const auto r = geometry::axis_angle_to_matrix(global_orient_body);
  const auto flip = torch::tensor({1.0, -1.0, -1.0}, r.options()).view({1, 3, 1});
  return geometry::matrix_to_axis_angle(r * flip);
}

}  // namespace mshape::pipeline
