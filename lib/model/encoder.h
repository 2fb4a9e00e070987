#pragma once
// ResNet-18 encoder over proxy representations (He et al. 2016), written with
// the LibTorch module API. Input [B,C,H,W] float32 proxies (C = 18: silhouette
// + 17 COCO joint heatmaps, values in [0,1], no normalisation — REFERENCE.md);
// output [B, 8*width] float32 features after global average pooling.

#include <mutex>

#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/pimpl.h>

#include "core/options.h"

namespace mshape::model {

struct EncoderOptions {
  int in_channels = 18;  // silhouette + 17 heatmaps
  int width = 64;        // channels of the first stage (64 = standard ResNet-18)
  void visit(OptionsVisitor& v) {
    v.field("in_channels", in_channels);
    v.field("width", width);
  }
  void check() const;
  int feature_dim() const { return 8 * width; }
};

// Two 3x3 convolutions with a residual connection (ResNet "BasicBlock").
class BasicBlockImpl : public torch::nn::Module {
 public:
  BasicBlockImpl(int in_planes, int planes, int stride);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  torch::nn::Sequential downsample_{nullptr};
};
TORCH_MODULE(BasicBlock);

class ResNet18EncoderImpl : public torch::nn::Module {
 public:
  explicit ResNet18EncoderImpl(const EncoderOptions& options = {});
  // x: [B,in_channels,H,W] float32 -> [B, feature_dim] float32. Safe to call
  // from several threads at once (inference), as long as none of them loads
  // or changes the parameters meanwhile.
  torch::Tensor forward(const torch::Tensor& x);
  const EncoderOptions& options() const { return options_; }

 private:
  EncoderOptions options_;
  std::mutex layout_mutex_;  // guards the one-time channels-last conversion in forward()
  torch::nn::Conv2d stem_conv_{nullptr};
  torch::nn::BatchNorm2d stem_bn_{nullptr};
  torch::nn::Sequential layer1_{nullptr}, layer2_{nullptr}, layer3_{nullptr}, layer4_{nullptr};
};
TORCH_MODULE(ResNet18Encoder);

}  // namespace mshape::model
