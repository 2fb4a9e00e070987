#pragma once
// Distribution head (paper Sec. 4 "Network Architecture"): an MLP with one
// 512-unit hidden layer and ELU, predicting diagonal Gaussians over SMPL pose
// θ (69) and shape β (10), a deterministic global rotation γ and a
// weak-perspective camera c = (s, tx, ty). 164 outputs with axis-angle γ
// (paper), 167 with the 6D rotation representation (successor, config option).

#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/pimpl.h>

#include <string>

#include "core/options.h"
#include "core/runtime.h"
#include "model/encoder.h"

namespace mshape::model {

// Parametrisation of the global rotation γ the head predicts.
enum class Rotation { kAxisAngle, k6d };
MSHAPE_ENUM_NAMES(Rotation, {Rotation::kAxisAngle, "axis_angle"}, {Rotation::k6d, "6d"})

struct HeadOptions {
  int hidden = 512;
  int num_pose = 69;  // 23 joints x axis-angle
  int num_betas = 10;
  Rotation rotation = Rotation::kAxisAngle;  // axis_angle (paper) or 6d
  double init_scale = 0.9;                   // initial weak-perspective scale s
  void visit(OptionsVisitor& v) {
    v.field("hidden", hidden);
    v.field("num_pose", num_pose);
    v.field("num_betas", num_betas);
    v.field("rotation", rotation);
    v.field("init_scale", init_scale);
  }
  void check() const;
  int rotation_dim() const { return rotation == Rotation::k6d ? 6 : 3; }
  int output_dim() const { return 2 * num_pose + 2 * num_betas + rotation_dim() + 3; }
};

// The raw γ output (Prediction::global_raw) that the head maps to `rotmat`
// [B,3,3]: axis-angle [B,3] for rotation_dim 3, the 6D representation's
// offset from the identity [B,6] for 6 (the head's bias, head.cpp). The
// inverse of forward()'s mapping, for answers whose R(γ) was changed after
// the network (pipeline::mirror_prediction, average_predictions).
torch::Tensor global_raw_from_rotmat(const torch::Tensor& rotmat, int64_t rotation_dim);

// Named network output; all [B,·] float32 on the network's device.
struct Prediction {
  torch::Tensor pose_mean;      // [B,69] axis-angle per body joint, radians
  torch::Tensor pose_log_var;   // [B,69] log σ²θ
  torch::Tensor shape_mean;     // [B,10] β
  torch::Tensor shape_log_var;  // [B,10] log σ²β
  torch::Tensor global_rotmat;  // [B,3,3] R(γ), body-to-camera-aligned root rotation
  torch::Tensor global_raw;     // [B,3] axis-angle or [B,6] 6D, as predicted
  torch::Tensor cam;            // [B,3] weak-perspective (s, tx, ty)

  torch::Tensor pose_var() const;       // exp(pose_log_var)
  torch::Tensor shape_var() const;      // exp(shape_log_var)
  torch::Tensor global_orient() const;  // [B,3] axis-angle of global_rotmat
};

class DistributionHeadImpl : public torch::nn::Module {
 public:
  DistributionHeadImpl(int feature_dim, const HeadOptions& options = {});
  // features: [B,feature_dim] -> Prediction.
  Prediction forward(const torch::Tensor& features);
  const HeadOptions& options() const { return options_; }

 private:
  HeadOptions options_;
  torch::nn::Linear fc1_{nullptr}, fc2_{nullptr};
};
TORCH_MODULE(DistributionHead);

struct NetworkOptions {
  EncoderOptions encoder;
  HeadOptions head;
  void visit(OptionsVisitor& v) {
    v.field("encoder", encoder);
    v.field("head", head);
  }
  void check() const {
    encoder.check();
    head.check();
  }
};

// Encoder + head: proxy [B,18,H,W] float32 -> Prediction.
class DistributionNetworkImpl : public torch::nn::Module {
 public:
  explicit DistributionNetworkImpl(const NetworkOptions& options = {});
  Prediction forward(const torch::Tensor& proxy);
  const NetworkOptions& options() const { return options_; }
  // Mixed precision (runtime.autocast, model/autocast.h): with "bf16" the
  // encoder runs under bf16 autocast on the input's device type and its
  // features are cast back to float32, so the head, the body layer and the
  // losses stay float32. "off" (default): everything float32.
  void set_autocast(Autocast mode);
  bool autocast() const { return autocast_; }

 private:
  NetworkOptions options_;
  bool autocast_ = false;
  ResNet18Encoder encoder_{nullptr};
  DistributionHead head_{nullptr};
};
TORCH_MODULE(DistributionNetwork);

}  // namespace mshape::model
