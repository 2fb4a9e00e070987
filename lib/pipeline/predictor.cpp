#include "pipeline/predictor.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"
#include <torch/nn/functional/upsampling.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include "body/default_model.h"
#include "core/error.h"
#include "encoding/proxy.h"
#include "geometry/rotation.h"
#include "synth/pose.h"

namespace mshape::pipeline {

void TestTimeAugmentation::check() const {
  MSHAPE_CHECK(!zooms.empty(), "zooms: needs at least one zoom (1 = the crop as given)");
  for (const double z : zooms)
    MSHAPE_CHECK(std::isfinite(z) && z >= 0.5 && z <= 2.0, "zooms: each zoom must be in [0.5, 2], got ", z);
}

std::string TestTimeAugmentation::describe() const {
  if (single_pass()) return "one view (the proxy as given)";
  std::string z;
  for (size_t i = 0; i < zooms.size(); ++i) z += fmt::format("{}{:g}", i ? ", " : "", zooms[i]);
  return fmt::format("{} view{} (zoom{} {}{})", views(), views() > 1 ? "s" : "",
                     zooms.size() > 1 ? "s" : "", z,
                     mirror ? (zooms.size() > 1 ? ", each also mirrored" : ", also mirrored") : "");
}

void PredictorOptions::check() const {
  MSHAPE_CHECK(batch_size >= 1, "batch_size must be >= 1, got ", batch_size);
  tta.check();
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
  return binarize_silhouette(out);
}

at::Tensor Predictor::binarize_silhouette(at::Tensor proxies) const {
  if (model_.info.encoding.supersample == 1)
    proxies.select(1, 0).copy_((proxies.select(1, 0) >= 0.5).to(proxies.scalar_type()));
  return proxies;
}

model::Prediction Predictor::predict(const at::Tensor& proxies_in) {
  const at::Tensor proxies = prepare(proxies_in);
  const TestTimeAugmentation& tta = options_.tta;
  if (tta.single_pass()) return forward_batches(proxies);
  torch::NoGradGuard no_grad;
  // Every view is one the training's framing jitter could have drawn (scale
  // ±0.2, docs/synthetic_data.md), so the network's answers to them are equally
  // good guesses whose errors are partly independent; their average is a
  // better one. Measured: docs/results.md "Test-time augmentation".
  std::vector<model::Prediction> views;
  for (const double zoom : tta.zooms) {
    at::Tensor x = proxies;
    if (zoom != 1.0) x = binarize_silhouette(encoding::zoom_proxies(proxies, zoom));
    for (int mirrored = 0; mirrored < (tta.mirror ? 2 : 1); ++mirrored) {
      model::Prediction p = mirrored
                                ? mirror_prediction(forward_batches(encoding::mirror_proxies(x)))
                                : forward_batches(x);
      // The zoomed crop's normalised coordinates are zoom × the original's
      // (about the centre), so its weak-perspective scale is zoom × ours.
      if (zoom != 1.0)
        p.cam = p.cam * torch::tensor({float(1.0 / zoom), 1.0f, 1.0f}, p.cam.options());
      views.push_back(std::move(p));
    }
  }
  return average_predictions(views);
}

model::Prediction Predictor::forward_batches(const at::Tensor& proxies) {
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

model::Prediction mirror_prediction(const model::Prediction& p) {
  TORCH_CHECK(p.pose_mean.dim() == 2 && p.pose_mean.size(1) == 3 * (synth::kSmplJoints - 1),
              "mirror_prediction: pose_mean must be [B,69], got ", p.pose_mean.sizes());
  // The body pose is entries 3..71 of synth::pose_mirror()'s 72 (the root is γ).
  const synth::PoseMirror& pm = synth::pose_mirror();
  std::vector<int64_t> index(pm.source.begin() + 3, pm.source.end());
  for (auto& i : index) i -= 3;
  const std::vector<float> sign(pm.sign.begin() + 3, pm.sign.end());
  const auto dev = p.pose_mean.device();
  const auto idx = torch::tensor(index, torch::TensorOptions().dtype(torch::kLong)).to(dev);
  const auto sgn = torch::tensor(sign, p.pose_mean.options());
  const auto M = torch::diag(torch::tensor({-1.0f, 1.0f, 1.0f}, p.global_rotmat.options()));
  model::Prediction m;
  m.pose_mean = p.pose_mean.index_select(1, idx) * sgn;
  m.pose_log_var = p.pose_log_var.index_select(1, idx);
  m.shape_mean = p.shape_mean;
  m.shape_log_var = p.shape_log_var;
  m.global_rotmat = M.matmul(p.global_rotmat).matmul(M);
  m.global_raw = model::global_raw_from_rotmat(m.global_rotmat, p.global_raw.size(1));
  m.cam = p.cam * torch::tensor({1.0f, -1.0f, 1.0f}, p.cam.options());
  return m;
}

model::Prediction average_predictions(const std::vector<model::Prediction>& views) {
  TORCH_CHECK(!views.empty(), "average_predictions: no predictions");
  if (views.size() == 1) return views[0];
  // One field of every view, stacked along a new dimension 0 (1 for the rotations).
  auto stacked = [&](torch::Tensor model::Prediction::*field, int64_t dim = 0) {
    std::vector<torch::Tensor> ts;
    for (const auto& v : views) ts.push_back(v.*field);
    return torch::stack(ts, dim);
  };
  // log of the mean variance, stable: logsumexp − log n.
  const double log_n = std::log(double(views.size()));
  model::Prediction m;
  m.pose_mean = stacked(&model::Prediction::pose_mean).mean(0);
  m.pose_log_var = torch::logsumexp(stacked(&model::Prediction::pose_log_var), 0) - log_n;
  m.shape_mean = stacked(&model::Prediction::shape_mean).mean(0);
  m.shape_log_var = torch::logsumexp(stacked(&model::Prediction::shape_log_var), 0) - log_n;
  m.global_rotmat = geometry::rotation_mean(stacked(&model::Prediction::global_rotmat, 1));
  m.global_raw = model::global_raw_from_rotmat(m.global_rotmat, views[0].global_raw.size(1));
  m.cam = stacked(&model::Prediction::cam).mean(0);
  return m;
}

at::Tensor camera_frame_orient(const at::Tensor& global_orient_body) {
  const auto r = geometry::axis_angle_to_matrix(global_orient_body);
  const auto flip = torch::tensor({1.0, -1.0, -1.0}, r.options()).view({1, 3, 1});
  return geometry::matrix_to_axis_angle(r * flip);
}

}  // namespace mshape::pipeline
