#include "model/encoder.h"

#include "core/torch_api.h"

#include "core/error.h"

namespace mshape::model {

namespace nn = torch::nn;

void EncoderOptions::check() const {
  MSHAPE_CHECK(in_channels > 0, "in_channels must be positive, got ", in_channels);
  MSHAPE_CHECK(width >= 4 && width % 4 == 0, "width must be a positive multiple of 4, got ",
               width);
}

BasicBlockImpl::BasicBlockImpl(int in_planes, int planes, int stride) {
  conv1_ = register_module(
      "conv1",
      nn::Conv2d(nn::Conv2dOptions(in_planes, planes, 3).stride(stride).padding(1).bias(false)));
  bn1_ = register_module("bn1", nn::BatchNorm2d(planes));
  conv2_ = register_module(
      "conv2", nn::Conv2d(nn::Conv2dOptions(planes, planes, 3).stride(1).padding(1).bias(false)));
  bn2_ = register_module("bn2", nn::BatchNorm2d(planes));
  if (stride != 1 || in_planes != planes) {
    downsample_ = register_module(
        "downsample",
        nn::Sequential(
            nn::Conv2d(nn::Conv2dOptions(in_planes, planes, 1).stride(stride).bias(false)),
            nn::BatchNorm2d(planes)));
  }
}

torch::Tensor BasicBlockImpl::forward(const torch::Tensor& x) {
  // In-place ReLU and residual add, as torchvision does: BatchNorm's backward
  // needs its input, not its output, and each saved activation avoided is one
  // large allocation (and its page faults) less per step.
  auto out = bn1_(conv1_(x)).relu_();
  out = bn2_(conv2_(out));
  out += downsample_ ? downsample_->forward(x) : x;
  return out.relu_();
}

namespace {
nn::Sequential make_stage(int in_planes, int planes, int stride) {
  return nn::Sequential(BasicBlock(in_planes, planes, stride), BasicBlock(planes, planes, 1));
}
}  // namespace

ResNet18EncoderImpl::ResNet18EncoderImpl(const EncoderOptions& options) : options_(options) {
  options_.check();
  const int w = options_.width;
  stem_conv_ = register_module(
      "stem_conv",
      nn::Conv2d(nn::Conv2dOptions(options_.in_channels, w, 7).stride(2).padding(3).bias(false)));
  stem_bn_ = register_module("stem_bn", nn::BatchNorm2d(w));
  layer1_ = register_module("layer1", make_stage(w, w, 1));
  layer2_ = register_module("layer2", make_stage(w, 2 * w, 2));
  layer3_ = register_module("layer3", make_stage(2 * w, 4 * w, 2));
  layer4_ = register_module("layer4", make_stage(4 * w, 8 * w, 2));
  // Kaiming init for convolutions and unit/zero BN as in torchvision.
  for (auto& m : modules(/*include_self=*/false)) {
    if (auto* conv = m->as<nn::Conv2d>()) {
      nn::init::kaiming_normal_(conv->weight, 0.0, torch::kFanOut, torch::kReLU);
    } else if (auto* bn = m->as<nn::BatchNorm2d>()) {
      nn::init::ones_(bn->weight);
      nn::init::zeros_(bn->bias);
    }
  }
}

torch::Tensor ResNet18EncoderImpl::forward(const torch::Tensor& x) {
  TORCH_CHECK(x.dim() == 4 && x.size(1) == options_.in_channels, "encoder input must be [B,",
              options_.in_channels, ",H,W], got ", x.sizes());
  // On CPU, LibTorch runs these convolutions through oneDNN, which reorders
  // NCHW tensors to its blocked layout and back around every call; NHWC
  // (channels-last) activations and weights avoid most of that: a training
  // step at 128² was 1.6-1.8x faster here (docs/performance.md). The weights
  // are converted once, here rather than at construction, because loading a
  // checkpoint replaces them with the layout they were saved in. The check and
  // the conversion sit under a lock: two threads running their first forward
  // at once must not both rewrite the parameters, nor one read a weight while
  // the other swaps its storage.
  torch::Tensor input = x;
  if (x.is_cpu()) {
    input = x.contiguous(at::MemoryFormat::ChannelsLast);
    std::lock_guard<std::mutex> lock(layout_mutex_);
    if (!stem_conv_->weight.is_contiguous(at::MemoryFormat::ChannelsLast)) {
      torch::NoGradGuard no_grad;
      for (auto& p : parameters()) {
        if (p.dim() == 4) p.set_data(p.data().contiguous(at::MemoryFormat::ChannelsLast));
      }
    }
  }
  auto h = stem_bn_(stem_conv_(input)).relu_();
  h = torch::max_pool2d(h, 3, 2, 1);
  h = layer4_->forward(layer3_->forward(layer2_->forward(layer1_->forward(h))));
  return torch::adaptive_avg_pool2d(h, {1, 1}).flatten(1);
}

}  // namespace mshape::model
