#pragma once
// A TensorFlow.js graph-model executor on LibTorch (CPU or CUDA tensors).
//
// Loads a TFJS "graph-model" (model.json: a TensorFlow GraphDef as JSON plus a
// weightsManifest; binary weight shards beside it) and runs it with torch ops.
//
// Semantics (as TensorFlow's, so outputs match tfjs to float rounding):
//  - values keep TensorFlow's layout: 4-D activations are NHWC; convolutions
//    run on a channels-last NCHW view, so no copies are made per layer;
//  - SAME padding is TF's asymmetric rule (total = max((ceil(in/s)-1)*s +
//    k_eff - in, 0), before = total/2, the extra pixel at the bottom/right);
//  - conv filters HWIO -> OIHW, depthwise [H,W,C,M] -> [C*M,1,H,W] with
//    groups = C, Conv2DBackpropInput [H,W,O,I] -> [I,O,H,W]; converted once
//    at load, together with fused biases;
//  - ResizeBilinear with half_pixel_centers, align_corners, or neither (TF's
//    legacy mapping);
//  - sub-graphs that depend only on constants are folded at load.
// Weights manifest dtypes: float32, int32, bool, and quantised float16,
// uint8/uint16 (value = q * scale + min, per tensor); shards of a group are
// concatenated, tensors back to back.
//
// Op types: Const, Placeholder, Identity, Conv2D, _FusedConv2D (fused_ops
// BiasAdd then optionally Relu, Relu6, Sigmoid, Elu, LeakyRelu),
// DepthwiseConv2dNative, FusedDepthwiseConv2dNative, Conv2DBackpropInput,
// AvgPool, MaxPool, Add, AddV2, AddN, Sub, Mul, RealDiv, FloorDiv, Maximum,
// Minimum, SquaredDifference, Sqrt, Rsqrt, Sigmoid, Tanh, Relu, Relu6,
// BiasAdd, ResizeBilinear, ArgMax, GatherNd, Cast, Reshape, ExpandDims,
// Squeeze, Pad, Pack, Unpack, ConcatV2. Anything else fails at load with
// "<model.json>: node '<name>': unsupported op '<Op>'".
//
// Thread safety: run() is const and may be called from several threads.

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>

namespace mshape::proxy {

// One signature input or output: "input:0", its TF dtype ("DT_INT32") and
// shape (-1 = any).
struct TfjsTensorSpec {
  std::string name;
  std::string dtype;
  std::vector<int64_t> shape;
};

class TfjsGraph {
 public:
  // Loads `json_path` and the shards its weightsManifest names (relative to
  // its folder) onto `device`. Throws mshape::Error naming the file (and the
  // node or weight) on a missing/corrupt file, an inconsistent manifest, an
  // unsupported op or dtype, or a dangling input.
  static TfjsGraph load(const std::string& json_path, c10::Device device = c10::Device("cpu"));

  const std::string& path() const;
  // From the model's "signature" (empty if it has none).
  const std::vector<TfjsTensorSpec>& inputs() const;
  const std::vector<TfjsTensorSpec>& outputs() const;
  int64_t num_parameters() const;  // elements of all float constants

  // Runs the graph under torch::InferenceMode. `feeds` maps placeholder names
  // ("input" or "input:0") to tensors of the placeholder's dtype and shape
  // (-1 dims free); `fetches` names outputs ("node" or "node:k"), default
  // the signature's outputs. Returns one tensor per fetch, TF layout.
  std::vector<at::Tensor> run(const std::map<std::string, at::Tensor>& feeds,
                              const std::vector<std::string>& fetches = {}) const;

  struct Impl;

 private:
  std::shared_ptr<const Impl> impl_;
};

// Quantisation entry of one weightsManifest tensor.
struct TfjsQuantization {
  std::string dtype;  // "" (none), "float16", "uint8", "uint16"
  double scale = 1.0;
  double min = 0.0;
};

// Decodes one weightsManifest tensor from its bytes (little-endian) into a
// contiguous CPU tensor: float32 for float data, int32, bool. `dtype` is the
// spec's dtype ("float32", "int32", "bool"). `size` must be exactly
// numel * bytes per stored element; throws mshape::Error naming `name`.
at::Tensor decode_tfjs_weight(const uint8_t* data, size_t size, const std::string& dtype,
                              const std::vector<int64_t>& shape, const TfjsQuantization& q,
                              const std::string& name);

}  // namespace mshape::proxy
