#pragma once
// Predictor: the trained network and the body model on one device, proxy
// representations in, per-image distributions out. Shared by `eval` and the
// demo.
//
//   auto model = mshape::pipeline::load_model_file("data/checkpoints/default.pt", device);
//   mshape::pipeline::Predictor p(std::move(model), body, device);
//   auto d = p.predict_all(proxies);   // [N,18,R,R] -> CPU tensors
//   d.shape_mean;  // [N,10]
//
// Batching: predict() runs the network on slices of at most
// options.batch_size proxies (eval mode, no grad) and concatenates; the
// results equal one big batch (batch norm uses its running statistics).
//
// Proxies at another resolution than the model's (ModelInfo::resolution):
// with resize = "bilinear" (default) they are resampled to R x R by bilinear
// interpolation (align_corners = false, i.e. pixel-centre aligned as the crop
// convention of data/proxy.h; antialiased when shrinking), then the silhouette
// channel is re-binarised at 0.5 — unless the model takes soft silhouettes
// (ModelInfo::supersample > 1), whose resampled coverage is kept as it is
// (antialiased shrinking is the area average they are). Heatmaps keep their shape because the
// training σ is itself proportional to the resolution (σ = heatmap_sigma·R/256).
// With resize = "reject" such proxies are an error naming both sizes.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

#include "body/body_model.h"
#include "core/options.h"
#include "model/distributions.h"
#include "model/head.h"
#include "pipeline/distribution_predictor.h"
#include "pipeline/model_file.h"

namespace mshape::pipeline {

// Proxies whose side is not the network's (above).
enum class Resize { kBilinear, kReject };
MSHAPE_ENUM_NAMES(Resize, {Resize::kBilinear, "bilinear"}, {Resize::kReject, "reject"})

// Test-time augmentation: the network answers several views of each proxy,
// the answers are mapped back to the proxy's own frame and averaged
// (average_predictions). Views: every zoom of `zooms` (encoding::zoom_proxies,
// about the crop's centre; 1 = the proxy as given), each also mirrored when
// `mirror` (encoding::mirror_proxies, answer mapped back by
// mirror_prediction). The network's cost is zooms.size() × (mirror ? 2 : 1).
// Config keys predictor.tta.mirror, predictor.tta.zooms. The default (6 views)
// is the measured best of docs/results.md "Test-time augmentation"; the
// paper's single pass is mirror = false, zooms = [1].
struct TestTimeAugmentation {
  bool mirror = true;
  std::vector<double> zooms = {0.93, 1.0, 1.07};  // each in [0.5, 2]
  void visit(OptionsVisitor& v) {
    v.field("mirror", mirror);
    v.field("zooms", zooms);
  }
  void check() const;
  // One view: the proxy as given.
  static TestTimeAugmentation none() { return {false, {1.0}}; }
  int views() const { return int(zooms.size()) * (mirror ? 2 : 1); }
  // Whether the one view is the proxy as given (the network's single pass).
  bool single_pass() const { return !mirror && zooms.size() == 1 && zooms[0] == 1.0; }
  // For reports: "6 views (zooms 0.93, 1, 1.07, each also mirrored)" or
  // "one view (the proxy as given)".
  std::string describe() const;
};

struct PredictorOptions {
  int batch_size = 64;              // proxies per network forward (docs/performance.md)
  Resize resize = Resize::kBilinear;  // bilinear or reject (see above)
  TestTimeAugmentation tta;         // views averaged per proxy (above)
  void visit(OptionsVisitor& v) {
    v.field("batch_size", batch_size);
    v.field("resize", resize);
    v.field("tta", tta);
  }
  void check() const;
};

// Per-image distributions, CPU float32 (model/distributions.h).
using model::Distributions;

// The trained network behind the DistributionPredictor seam
// (pipeline/distribution_predictor.h).
class Predictor : public DistributionPredictor {
 public:
  // The one way apps build a Predictor from files (eval, demo, bench):
  //  - `checkpoint`: a model file, training checkpoint or run folder
  //    (load_model_file); missing: one-line error naming it and the default;
  //  - the body model: `body_model` when not empty; else the one the network
  //    was trained with (ModelInfo::body_model) when that file exists; else the
  //    embedded open body model (body::kDefaultBodyModelPath), with a warning
  //    when the model file named another; missing: one-line error saying how
  //    to build it.
  static std::unique_ptr<Predictor> from_checkpoint(const std::string& checkpoint,
                                                    const std::string& body_model,
                                                    const c10::Device& device,
                                                    PredictorOptions options = {});

  // `body` is the (neutral) body model predictions are posed with; it is
  // moved to `device` (float32). Its β count must equal the model's.
  Predictor(LoadedModel model, body::BodyModel body, const c10::Device& device,
            PredictorOptions options = {});

  // proxies: [N,18,H,W] float32 (any device), N >= 1. Outputs on the CPU.
  // The network runs on batches of options.batch_size (see above), once per
  // view of options.tta, and the views' answers are averaged.
  model::Prediction predict(const at::Tensor& proxies);
  // distributions(predict(proxies)).
  Distributions predict_all(const at::Tensor& proxies) override;
  static Distributions distributions(const model::Prediction& prediction);
  // tpose_vertices / posed_vertices (DistributionPredictor) run the body
  // model in batches of options.batch_size.
  int vertex_batch() const override { return options_.batch_size; }

  // The proxies resampled to the model's resolution (or checked, see above).
  at::Tensor prepare(const at::Tensor& proxies) const;

  const ModelInfo& info() const override { return model_.info; }
  ModelSummary summary() const override;
  const model::NetworkOptions& network_options() const { return model_.network; }
  const LoadedModel& model() const { return model_; }
  body::BodyModel& body() override { return body_; }
  const c10::Device& device() const override { return device_; }
  // The body model file (from_checkpoint; "" when built from objects).
  const std::string& body_model_path() const override { return body_model_path_; }
  const PredictorOptions& options() const { return options_; }
  int resolution() const { return model_.info.encoding.resolution; }

 private:
  LoadedModel model_;
  body::BodyModel body_;
  c10::Device device_;
  PredictorOptions options_;
  std::string body_model_path_;
  // The network on prepared proxies, in batches; CPU outputs.
  model::Prediction forward_batches(const at::Tensor& proxies);
  // Re-thresholds channel 0 at 0.5 in place when the model takes 0/1
  // silhouettes (ModelInfo::supersample == 1) after a resampling.
  at::Tensor binarize_silhouette(at::Tensor proxies) const;
};

// The prediction `p` (any device) mapped through the left/right reflection
// x -> -x of the body and camera frames: what a perfect network would answer
// for the mirror image of p's input. Joint j of the pose takes its partner's
// rotation with axis (x, y, z) -> (x, -y, -z) (synth::mirror_pose) and its
// partner's log-variance; R(γ) -> M·R(γ)·M, M = diag(-1, 1, 1); the camera's
// tx -> -tx; global_raw is re-derived from the new R in the head's
// representation. β and its variance are kept: the shape space is taken to
// be left/right symmetric (exactly so for the open body model, whose shape
// factors act on both sides alike; approximately for SMPL). An involution.
model::Prediction mirror_prediction(const model::Prediction& p);

// The average of n >= 1 predictions of the same inputs (one tensor row per
// input in each), e.g. the test-time views mapped back: means averaged,
// variances averaged (the views' errors are strongly correlated, so not a
// product of Gaussians; each log-variance is the log of the mean variance),
// R(γ) the chordal mean (geometry::rotation_mean), the camera averaged.
model::Prediction average_predictions(const std::vector<model::Prediction>& views);

// γ (body frame, [N,3]) -> the root rotation in the camera frame of
// render/camera.h, diag(1,-1,-1)·R(γ), as axis-angle [N,3] (the frame SSP-3D
// and 3DPW store their global orientation in).
at::Tensor camera_frame_orient(const at::Tensor& global_orient_body);

}  // namespace mshape::pipeline
