#pragma once
// Internals of the TFJS graph executor (proxy/tfjs_graph.h), shared by its
// three files and by nothing else:
//   tfjs_loader.cpp  model.json + weight shards -> a topologically sorted,
//                    constant-folded node list (the only code that reads JSON);
//   tfjs_ops.cpp     the op kernels: one node evaluated on resolved inputs;
//   tfjs_graph.cpp   the executor: feeds, scheduling, reference counting.
// Tensors keep TensorFlow's layout (4-D activations NHWC), as in the public
// header.

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>

#include "proxy/tfjs_graph.h"

namespace mshape::proxy::tfjs {

// One kernel per value; several TF op names may share one (see op_table()).
enum class Op {
  kConst,
  kPlaceholder,
  kIdentity,
  kConv2D,
  kDepthwise,
  kConvBackpropInput,
  kAvgPool,
  kMaxPool,
  kAdd,
  kAddN,
  kSub,
  kMul,
  kRealDiv,
  kFloorDiv,
  kMaximum,
  kMinimum,
  kSquaredDifference,
  kSqrt,
  kRsqrt,
  kSigmoid,
  kTanh,
  kRelu,
  kRelu6,
  kBiasAdd,
  kResizeBilinear,
  kArgMax,
  kGatherNd,
  kCast,
  kReshape,
  kExpandDims,
  kSqueeze,
  kPad,
  kPack,
  kUnpack,
  kConcatV2
};

// TF op name ("AddV2") -> kernel.
const std::unordered_map<std::string, Op>& op_table();

enum class Padding { kValid, kSame, kExplicit };
enum class Act { kNone, kRelu, kRelu6, kSigmoid, kElu, kLeakyRelu };

struct Ref {
  int node = -1;
  int output = 0;
};

struct Node {
  std::string name;
  std::string op_name;
  Op op = Op::kIdentity;
  std::vector<Ref> inputs;  // data inputs only (control deps dropped)

  // Decoded attributes (those the op uses).
  int64_t stride_h = 1, stride_w = 1, dilation_h = 1, dilation_w = 1;
  int64_t ksize_h = 1, ksize_w = 1;
  Padding padding = Padding::kValid;
  std::vector<int64_t> explicit_pads;  // 8 values, NHWC (before, after) pairs
  bool has_bias = false;
  Act act = Act::kNone;
  double alpha = 0.2;  // LeakyRelu
  bool align_corners = false, half_pixel_centers = false;
  int64_t axis = 0, num = 0;
  std::vector<int64_t> squeeze_dims;
  c10::ScalarType dst_type = c10::kFloat;
  std::vector<int64_t> placeholder_shape;
  std::string placeholder_dtype;

  // Constants: a Const node's value, or a folded node's outputs.
  std::vector<at::Tensor> values;
  bool is_const = false;
  // Convolutions with constant filters: torch-layout weight and bias.
  at::Tensor weight, bias;
};

// TF dtype name ("DT_INT32") -> torch dtype; throws naming `where`.
c10::ScalarType tf_dtype(const std::string& t, const std::string& where);

// Filters in torch layout (converted once at load when constant).
at::Tensor conv_filter(const at::Tensor& hwio);       // [H,W,I,O] -> [O,I,H,W]
at::Tensor depthwise_filter(const at::Tensor& hwcm);  // [H,W,C,M] -> [C*M,1,H,W]
at::Tensor transpose_filter(const at::Tensor& hwoi);  // [H,W,O,I] -> [I,O,H,W]

// Evaluates one node on its resolved inputs (Const and Placeholder are the
// executor's). Throws mshape::Error or c10::Error without the node's name;
// TfjsGraph::Impl::eval_checked adds it.
std::vector<at::Tensor> eval_node(const Node& n, const std::vector<at::Tensor>& in);

}  // namespace mshape::proxy::tfjs

namespace mshape::proxy {

// A loaded graph: immutable after TfjsGraph::load, shared by copies.
struct TfjsGraph::Impl {
  std::string path;
  c10::Device device{c10::kCPU};
  std::vector<tfjs::Node> nodes;  // topological order
  std::unordered_map<std::string, int> index;
  std::vector<TfjsTensorSpec> inputs, outputs;
  int64_t num_parameters = 0;

  // "<model.json>: node '<name>'", the prefix of every node error.
  std::string where(const tfjs::Node& n) const;
  // "name" or "name:k" -> node index and output; throws naming `ctx`.
  tfjs::Ref parse_ref(const std::string& s, const std::string& ctx) const;
  // tfjs::eval_node with the node's name and op added to any error.
  std::vector<at::Tensor> eval_checked(const tfjs::Node& n,
                                       const std::vector<at::Tensor>& in) const;
  // Nodes needed for `targets`, in topological order.
  std::vector<int> schedule(const std::vector<tfjs::Ref>& targets) const;
};

}  // namespace mshape::proxy
