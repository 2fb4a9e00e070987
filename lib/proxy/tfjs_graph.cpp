#include "proxy/tfjs_graph.h"

#include <torch/torch.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <unordered_map>

#include "core/error.h"
#include "io/json.h"

namespace mshape::proxy {

namespace {

using io::Json;

// ---- attribute decoding -------------------------------------------------

std::string base64_decode(const std::string& in, const std::string& where) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+' || c == '-') return 62;
    if (c == '/' || c == '_') return 63;
    return -1;
  };
  std::string out;
  int bits = 0;
  uint32_t acc = 0;
  for (char c : in) {
    if (c == '=') break;
    const int v = val(c);
    MSHAPE_CHECK(v >= 0, where, ": invalid base64 string attribute");
    acc = (acc << 6) | uint32_t(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(char((acc >> bits) & 0xff));
    }
  }
  return out;
}

int64_t json_int(const Json& v, const std::string& where) {
  if (v.is_number()) return v.as_int();
  MSHAPE_CHECK(v.is_string(), where, ": expected an integer attribute");
  try {
    size_t used = 0;
    const int64_t x = std::stoll(v.as_string(), &used);
    MSHAPE_CHECK(used == v.as_string().size(), where, ": bad integer '", v.as_string(), "'");
    return x;
  } catch (const std::logic_error&) {
    fail(where, ": bad integer '", v.as_string(), "'");
  }
}

// Accessors for one node's "attr" object; `where` = "file: node 'name'".
struct Attrs {
  const Json* attr = nullptr;
  std::string where;

  const Json* get(const std::string& key) const {
    if (!attr || !attr->contains(key)) return nullptr;
    return &attr->at(key);
  }
  std::string ctx(const std::string& key) const { return str_cat(where, ": attr '", key, "'"); }
  int64_t i(const std::string& key, int64_t fallback) const {
    const Json* a = get(key);
    return a && a->contains("i") ? json_int(a->at("i"), ctx(key)) : fallback;
  }
  double f(const std::string& key, double fallback) const {
    const Json* a = get(key);
    return a && a->contains("f") ? a->at("f").as_number() : fallback;
  }
  bool b(const std::string& key, bool fallback) const {
    const Json* a = get(key);
    return a && a->contains("b") ? a->at("b").as_bool() : fallback;
  }
  std::string s(const std::string& key, const std::string& fallback) const {
    const Json* a = get(key);
    return a && a->contains("s") ? base64_decode(a->at("s").as_string(), ctx(key)) : fallback;
  }
  std::string type(const std::string& key, const std::string& fallback) const {
    const Json* a = get(key);
    return a && a->contains("type") ? a->at("type").as_string() : fallback;
  }
  std::vector<int64_t> ints(const std::string& key) const {
    std::vector<int64_t> out;
    const Json* a = get(key);
    if (a && a->contains("list") && a->at("list").contains("i"))
      for (const auto& v : a->at("list").at("i").as_array()) out.push_back(json_int(v, ctx(key)));
    return out;
  }
  std::vector<std::string> strs(const std::string& key) const {
    std::vector<std::string> out;
    const Json* a = get(key);
    if (a && a->contains("list") && a->at("list").contains("s"))
      for (const auto& v : a->at("list").at("s").as_array())
        out.push_back(base64_decode(v.as_string(), ctx(key)));
    return out;
  }
};

c10::ScalarType tf_dtype(const std::string& t, const std::string& where) {
  if (t == "DT_FLOAT" || t == "DT_HALF" || t == "DT_DOUBLE") return torch::kFloat;
  if (t == "DT_INT32") return torch::kInt;
  if (t == "DT_INT64") return torch::kLong;
  if (t == "DT_BOOL") return torch::kBool;
  if (t == "DT_UINT8") return torch::kByte;
  fail(where, ": unsupported dtype ", t);
}

std::vector<int64_t> json_shape(const Json& shape, const std::string& where) {
  std::vector<int64_t> out;
  if (shape.contains("dim"))
    for (const auto& d : shape.at("dim").as_array())
      out.push_back(d.contains("size") ? json_int(d.at("size"), where) : -1);
  return out;
}

// ---- graph --------------------------------------------------------------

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
  kPack,
  kUnpack,
  kConcatV2
};

const std::unordered_map<std::string, Op>& op_table() {
  static const std::unordered_map<std::string, Op> t = {
      {"Const", Op::kConst},
      {"Placeholder", Op::kPlaceholder},
      {"Identity", Op::kIdentity},
      {"Conv2D", Op::kConv2D},
      {"_FusedConv2D", Op::kConv2D},
      {"DepthwiseConv2dNative", Op::kDepthwise},
      {"FusedDepthwiseConv2dNative", Op::kDepthwise},
      {"Conv2DBackpropInput", Op::kConvBackpropInput},
      {"AvgPool", Op::kAvgPool},
      {"MaxPool", Op::kMaxPool},
      {"Add", Op::kAdd},
      {"AddV2", Op::kAdd},
      {"AddN", Op::kAddN},
      {"Sub", Op::kSub},
      {"Mul", Op::kMul},
      {"RealDiv", Op::kRealDiv},
      {"FloorDiv", Op::kFloorDiv},
      {"Maximum", Op::kMaximum},
      {"Minimum", Op::kMinimum},
      {"SquaredDifference", Op::kSquaredDifference},
      {"Sqrt", Op::kSqrt},
      {"Rsqrt", Op::kRsqrt},
      {"Sigmoid", Op::kSigmoid},
      {"Tanh", Op::kTanh},
      {"Relu", Op::kRelu},
      {"Relu6", Op::kRelu6},
      {"BiasAdd", Op::kBiasAdd},
      {"ResizeBilinear", Op::kResizeBilinear},
      {"ArgMax", Op::kArgMax},
      {"GatherNd", Op::kGatherNd},
      {"Cast", Op::kCast},
      {"Reshape", Op::kReshape},
      {"ExpandDims", Op::kExpandDims},
      {"Squeeze", Op::kSqueeze},
      {"Pack", Op::kPack},
      {"Unpack", Op::kUnpack},
      {"ConcatV2", Op::kConcatV2},
  };
  return t;
}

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
  c10::ScalarType dst_type = torch::kFloat;
  std::vector<int64_t> placeholder_shape;
  std::string placeholder_dtype;

  // Constants: a Const node's value, or a folded node's outputs.
  std::vector<at::Tensor> values;
  bool is_const = false;
  // Convolutions with constant filters: torch-layout weight and bias.
  at::Tensor weight, bias;
};

struct Pad4 {
  int64_t top = 0, bottom = 0, left = 0, right = 0;
};

int64_t same_total(int64_t in, int64_t k, int64_t s, int64_t d) {
  const int64_t k_eff = (k - 1) * d + 1;
  const int64_t out = (in + s - 1) / s;
  return std::max<int64_t>((out - 1) * s + k_eff - in, 0);
}

Pad4 conv_pads(const Node& n, int64_t in_h, int64_t in_w, int64_t k_h, int64_t k_w) {
  Pad4 p;
  if (n.padding == Padding::kSame) {
    const int64_t th = same_total(in_h, k_h, n.stride_h, n.dilation_h);
    const int64_t tw = same_total(in_w, k_w, n.stride_w, n.dilation_w);
    p.top = th / 2;
    p.bottom = th - p.top;
    p.left = tw / 2;
    p.right = tw - p.left;
  } else if (n.padding == Padding::kExplicit) {
    p.top = n.explicit_pads[2];
    p.bottom = n.explicit_pads[3];
    p.left = n.explicit_pads[4];
    p.right = n.explicit_pads[5];
  }
  return p;
}

at::Tensor apply_act(at::Tensor y, const Node& n) {
  switch (n.act) {
    case Act::kNone:
      return y;
    case Act::kRelu:
      return y.relu_();
    case Act::kRelu6:
      return y.clamp_(0, 6);
    case Act::kSigmoid:
      return y.sigmoid_();
    case Act::kElu:
      return torch::elu(y);
    case Act::kLeakyRelu:
      return torch::leaky_relu(y, n.alpha);
  }
  return y;
}

// Filters in torch layout.
at::Tensor conv_filter(const at::Tensor& hwio) {  // [H,W,I,O] -> [O,I,H,W]
  return hwio.to(torch::kFloat).permute({3, 2, 0, 1}).contiguous();
}
at::Tensor depthwise_filter(const at::Tensor& hwcm) {  // [H,W,C,M] -> [C*M,1,H,W]
  const auto s = hwcm.sizes();
  return hwcm.to(torch::kFloat)
      .permute({2, 3, 0, 1})
      .reshape({s[2] * s[3], 1, s[0], s[1]})
      .contiguous();
}
at::Tensor transpose_filter(const at::Tensor& hwoi) {  // [H,W,O,I] -> [I,O,H,W]
  return hwoi.to(torch::kFloat).permute({3, 2, 0, 1}).contiguous();
}

std::vector<int64_t> int_values(const at::Tensor& t) {
  const auto c = t.to(torch::kCPU).to(torch::kLong).contiguous();
  return std::vector<int64_t>(c.data_ptr<int64_t>(), c.data_ptr<int64_t>() + c.numel());
}

int64_t norm_axis(int64_t axis, int64_t rank) { return axis < 0 ? axis + rank : axis; }

// x: [N,H,W,C] -> conv on the channels-last NCHW view -> [N,H',W',O].
at::Tensor run_conv(const Node& n, const at::Tensor& x, const at::Tensor& w, const at::Tensor& b,
                    int64_t groups) {
  MSHAPE_CHECK(x.dim() == 4, "input must be 4-D NHWC, got ", x.dim(), "-D");
  at::Tensor xn = x.permute({0, 3, 1, 2});
  const Pad4 p = conv_pads(n, xn.size(2), xn.size(3), w.size(2), w.size(3));
  std::vector<int64_t> pad = {0, 0};
  if (p.top == p.bottom && p.left == p.right) {
    pad = {p.top, p.left};
  } else {
    xn = at::constant_pad_nd(xn, {p.left, p.right, p.top, p.bottom}, 0.0);
  }
  at::Tensor y =
      at::conv2d(xn, w, b, {n.stride_h, n.stride_w}, pad, {n.dilation_h, n.dilation_w}, groups);
  return apply_act(y, n).permute({0, 2, 3, 1});
}

// Conv2DBackpropInput(input_sizes, filter, out_backprop): the transposed
// convolution; the full output is cropped (or zero-extended) to input_sizes
// with the forward conv's SAME/VALID offsets.
at::Tensor run_conv_transpose(const Node& n, const std::vector<int64_t>& out_sizes,
                              const at::Tensor& x, const at::Tensor& w) {
  MSHAPE_CHECK(x.dim() == 4 && out_sizes.size() == 4, "expected 4-D NHWC input and input_sizes");
  const at::Tensor xn = x.permute({0, 3, 1, 2});
  at::Tensor y = at::conv_transpose2d(xn, w, {}, {n.stride_h, n.stride_w}, {0, 0}, {0, 0}, 1,
                                      {n.dilation_h, n.dilation_w});
  const int64_t oh = out_sizes[1], ow = out_sizes[2];
  const Pad4 p = conv_pads(n, oh, ow, w.size(2), w.size(3));
  // Output rows [top, top + oh) of the full result; negative pads extend.
  const int64_t fh = y.size(2), fw = y.size(3);
  y = at::constant_pad_nd(y, {-p.left, p.left + ow - fw, -p.top, p.top + oh - fh}, 0.0);
  return y.permute({0, 2, 3, 1});
}

at::Tensor run_pool(const Node& n, const at::Tensor& x, bool max) {
  MSHAPE_CHECK(x.dim() == 4, "input must be 4-D NHWC");
  at::Tensor xn = x.permute({0, 3, 1, 2});
  Pad4 p;
  if (n.padding == Padding::kSame) {
    const int64_t th = same_total(xn.size(2), n.ksize_h, n.stride_h, 1);
    const int64_t tw = same_total(xn.size(3), n.ksize_w, n.stride_w, 1);
    p = {th / 2, th - th / 2, tw / 2, tw - tw / 2};
  }
  at::Tensor y;
  if (max) {
    if (p.top != p.bottom || p.left != p.right) {
      xn = at::constant_pad_nd(xn, {p.left, p.right, p.top, p.bottom},
                               -std::numeric_limits<double>::infinity());
      p = {};
    }
    y = at::max_pool2d(xn, {n.ksize_h, n.ksize_w}, {n.stride_h, n.stride_w}, {p.top, p.left});
  } else {
    MSHAPE_CHECK(p.top == p.bottom && p.left == p.right,
                 "AvgPool with asymmetric SAME padding is not supported");
    // TF averages over the valid pixels only.
    y = at::avg_pool2d(xn, {n.ksize_h, n.ksize_w}, {n.stride_h, n.stride_w}, {p.top, p.left},
                       /*ceil_mode=*/false, /*count_include_pad=*/false);
  }
  return y.permute({0, 2, 3, 1});
}

// TF's legacy bilinear mapping (align_corners = half_pixel_centers = false):
// src = dst * in / out, separable lerp along H then W.
at::Tensor resize_legacy(const at::Tensor& x, int64_t oh, int64_t ow) {
  auto axis_lerp = [](const at::Tensor& t, int64_t dim, int64_t out) {
    const int64_t in = t.size(dim);
    const auto opts = torch::TensorOptions().device(t.device());
    const at::Tensor src = torch::arange(out, opts.dtype(torch::kFloat)) * (float(in) / float(out));
    const at::Tensor i0 = src.floor().clamp_max(in - 1);
    const at::Tensor i1 = (i0 + 1).clamp_max(in - 1);
    std::vector<int64_t> shape(t.dim(), 1);
    shape[dim] = out;
    const at::Tensor f = (src - i0).view(shape);
    const at::Tensor a = t.index_select(dim, i0.to(torch::kLong));
    const at::Tensor b = t.index_select(dim, i1.to(torch::kLong));
    return a + (b - a) * f;
  };
  return axis_lerp(axis_lerp(x, 1, oh), 2, ow);
}

at::Tensor gather_nd(const at::Tensor& params, const at::Tensor& indices) {
  const int64_t k = indices.size(-1);
  MSHAPE_CHECK(k <= params.dim(), "GatherNd index depth ", k, " exceeds params rank ",
               params.dim());
  std::vector<int64_t> out_shape(indices.sizes().begin(), indices.sizes().end() - 1);
  std::vector<int64_t> flat_shape = {1};
  for (int64_t d = 0; d < k; ++d) flat_shape[0] *= params.size(d);
  for (int64_t d = k; d < params.dim(); ++d) {
    out_shape.push_back(params.size(d));
    flat_shape.push_back(params.size(d));
  }
  const at::Tensor idx = indices.to(torch::kLong).reshape({-1, k});
  at::Tensor lin = torch::zeros({idx.size(0)}, idx.options());
  for (int64_t d = 0; d < k; ++d) lin = lin * params.size(d) + idx.select(1, d);
  MSHAPE_CHECK(lin.numel() == 0 ||
                   (lin.min().item<int64_t>() >= 0 && lin.max().item<int64_t>() < flat_shape[0]),
               "GatherNd index out of range");
  return params.reshape(flat_shape).index_select(0, lin).reshape(out_shape);
}

}  // namespace

// ---- the executor ---------------------------------------------------------

struct TfjsGraph::Impl {
  std::string path;
  c10::Device device{c10::kCPU};
  std::vector<Node> nodes;  // topological order
  std::unordered_map<std::string, int> index;
  std::vector<TfjsTensorSpec> inputs, outputs;
  int64_t num_parameters = 0;

  std::string where(const Node& n) const { return str_cat(path, ": node '", n.name, "'"); }

  Ref parse_ref(const std::string& s, const std::string& ctx) const {
    std::string name = s;
    int out = 0;
    const auto colon = s.rfind(':');
    if (colon != std::string::npos && colon + 1 < s.size() &&
        std::all_of(s.begin() + colon + 1, s.end(), ::isdigit)) {
      name = s.substr(0, colon);
      out = std::stoi(s.substr(colon + 1));
    }
    const auto it = index.find(name);
    MSHAPE_CHECK(it != index.end(), ctx, ": input '", s, "' names no node");
    return {it->second, out};
  }

  // Evaluates one node on resolved inputs.
  std::vector<at::Tensor> eval(const Node& n, const std::vector<at::Tensor>& in) const {
    auto need = [&](size_t k) {
      MSHAPE_CHECK(in.size() >= k, "expected ", k, " inputs, got ", in.size());
    };
    switch (n.op) {
      case Op::kConst:
      case Op::kPlaceholder:
        break;  // handled by the caller
      case Op::kIdentity:
        need(1);
        return {in[0]};
      case Op::kConv2D: {
        need(n.has_bias ? 3 : 2);
        const at::Tensor w = n.weight.defined() ? n.weight : conv_filter(in[1]);
        const at::Tensor b =
            n.has_bias ? (n.bias.defined() ? n.bias : in[2].to(torch::kFloat)) : at::Tensor();
        return {run_conv(n, in[0], w, b, 1)};
      }
      case Op::kDepthwise: {
        need(n.has_bias ? 3 : 2);
        const at::Tensor w = n.weight.defined() ? n.weight : depthwise_filter(in[1]);
        const at::Tensor b =
            n.has_bias ? (n.bias.defined() ? n.bias : in[2].to(torch::kFloat)) : at::Tensor();
        return {run_conv(n, in[0], w, b, in[0].size(3))};
      }
      case Op::kConvBackpropInput: {
        need(3);
        const at::Tensor w = n.weight.defined() ? n.weight : transpose_filter(in[1]);
        return {run_conv_transpose(n, int_values(in[0]), in[2], w)};
      }
      case Op::kAvgPool:
        need(1);
        return {run_pool(n, in[0], false)};
      case Op::kMaxPool:
        need(1);
        return {run_pool(n, in[0], true)};
      case Op::kAdd:
        need(2);
        return {in[0] + in[1]};
      case Op::kAddN: {
        need(1);
        at::Tensor s = in[0].clone();
        for (size_t i = 1; i < in.size(); ++i) s.add_(in[i]);
        return {s};
      }
      case Op::kSub:
        need(2);
        return {in[0] - in[1]};
      case Op::kMul:
        need(2);
        return {in[0] * in[1]};
      case Op::kRealDiv:
        need(2);
        return {in[0] / in[1]};
      case Op::kFloorDiv:
        need(2);
        return {torch::div(in[0], in[1], "floor")};
      case Op::kMaximum:
        need(2);
        return {torch::maximum(in[0], in[1])};
      case Op::kMinimum:
        need(2);
        return {torch::minimum(in[0], in[1])};
      case Op::kSquaredDifference: {
        need(2);
        const at::Tensor d = in[0] - in[1];
        return {d * d};
      }
      case Op::kSqrt:
        need(1);
        return {in[0].sqrt()};
      case Op::kRsqrt:
        need(1);
        return {in[0].rsqrt()};
      case Op::kSigmoid:
        need(1);
        return {in[0].sigmoid()};
      case Op::kTanh:
        need(1);
        return {in[0].tanh()};
      case Op::kRelu:
        need(1);
        return {in[0].relu()};
      case Op::kRelu6:
        need(1);
        return {in[0].clamp(0, 6)};
      case Op::kBiasAdd:
        need(2);
        return {in[0] + in[1]};
      case Op::kResizeBilinear: {
        need(2);
        const auto size = int_values(in[1]);
        MSHAPE_CHECK(in[0].dim() == 4 && size.size() == 2, "expected 4-D NHWC input and size[2]");
        const at::Tensor x = in[0].to(torch::kFloat);
        if (!n.align_corners && !n.half_pixel_centers) return {resize_legacy(x, size[0], size[1])};
        // half_pixel_centers == torch's align_corners=false mapping.
        const at::Tensor y =
            at::upsample_bilinear2d(x.permute({0, 3, 1, 2}), size, n.align_corners);
        return {y.permute({0, 2, 3, 1})};
      }
      case Op::kArgMax: {
        need(2);
        const int64_t dim = norm_axis(int_values(in[1]).at(0), in[0].dim());
        return {in[0].argmax(dim).to(n.dst_type)};
      }
      case Op::kGatherNd:
        need(2);
        return {gather_nd(in[0], in[1])};
      case Op::kCast:
        need(1);
        return {in[0].to(n.dst_type)};
      case Op::kReshape:
        need(2);
        return {in[0].reshape(int_values(in[1]))};
      case Op::kExpandDims: {
        need(2);
        return {in[0].unsqueeze(norm_axis(int_values(in[1]).at(0), in[0].dim() + 1))};
      }
      case Op::kSqueeze: {
        need(1);
        if (n.squeeze_dims.empty()) return {in[0].squeeze()};
        std::vector<int64_t> dims;
        for (int64_t d : n.squeeze_dims) dims.push_back(norm_axis(d, in[0].dim()));
        std::sort(dims.rbegin(), dims.rend());
        at::Tensor y = in[0];
        for (int64_t d : dims) {
          MSHAPE_CHECK(y.size(d) == 1, "cannot squeeze dim ", d, " of size ", y.size(d));
          y = y.squeeze(d);
        }
        return {y};
      }
      case Op::kPack: {
        need(1);
        return {torch::stack(in, norm_axis(n.axis, in[0].dim() + 1))};
      }
      case Op::kUnpack: {
        need(1);
        auto parts = in[0].unbind(norm_axis(n.axis, in[0].dim()));
        return std::vector<at::Tensor>(parts.begin(), parts.end());
      }
      case Op::kConcatV2: {
        need(2);
        std::vector<at::Tensor> parts(in.begin(), in.end() - 1);
        return {torch::cat(parts, norm_axis(int_values(in.back()).at(0), parts[0].dim()))};
      }
    }
    fail("internal: no kernel for ", n.op_name);
  }

  std::vector<at::Tensor> eval_checked(const Node& n, const std::vector<at::Tensor>& in) const {
    try {
      return eval(n, in);
    } catch (const mshape::Error& e) {
      fail(where(n), " (", n.op_name, "): ", e.what());
    } catch (const c10::Error& e) {
      const std::string msg = e.what_without_backtrace();
      fail(where(n), " (", n.op_name, "): ", msg.substr(0, msg.find('\n')));
    }
  }

  // Nodes needed for `targets`, in topological order.
  std::vector<int> schedule(const std::vector<Ref>& targets) const {
    std::vector<char> need(nodes.size(), 0);
    std::vector<int> stack;
    for (const auto& r : targets) stack.push_back(r.node);
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      if (need[i]) continue;
      need[i] = 1;
      if (nodes[i].is_const) continue;
      for (const auto& r : nodes[i].inputs) stack.push_back(r.node);
    }
    std::vector<int> order;
    for (size_t i = 0; i < nodes.size(); ++i)
      if (need[i]) order.push_back(int(i));
    return order;
  }
};

namespace {

std::vector<uint8_t> read_file(const std::string& path, const std::string& ctx) {
  std::ifstream f(path, std::ios::binary);
  MSHAPE_CHECK(f, ctx, ": cannot open weight shard ", path);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(f), {});
}

}  // namespace

at::Tensor decode_tfjs_weight(const uint8_t* data, size_t size, const std::string& dtype,
                              const std::vector<int64_t>& shape, const TfjsQuantization& q,
                              const std::string& name) {
  int64_t numel = 1;
  for (int64_t d : shape) {
    MSHAPE_CHECK(d >= 0, name, ": negative dimension in shape");
    numel *= d;
  }
  const std::string stored = q.dtype.empty() ? dtype : q.dtype;
  size_t elem = 0;
  c10::ScalarType st;
  if (stored == "float32")
    elem = 4, st = torch::kFloat;
  else if (stored == "int32")
    elem = 4, st = torch::kInt;
  else if (stored == "bool")
    elem = 1, st = torch::kBool;
  else if (stored == "float16")
    elem = 2, st = torch::kHalf;
  else if (stored == "uint8")
    elem = 1, st = torch::kByte;
  else if (stored == "uint16")
    elem = 2, st = torch::kInt16;  // reinterpreted below
  else
    fail(name, ": unsupported weight dtype '", stored, "'");
  MSHAPE_CHECK(dtype == "float32" || dtype == "int32" || dtype == "bool", name,
               ": unsupported weight dtype '", dtype, "'");
  MSHAPE_CHECK(size == size_t(numel) * elem, name, ": expected ", size_t(numel) * elem,
               " bytes, got ", size);
  at::Tensor raw = torch::empty({numel}, torch::TensorOptions().dtype(st));
  if (size) std::memcpy(raw.data_ptr(), data, size);
  at::Tensor out;
  if (stored == "uint16") {
    out = raw.to(torch::kInt).bitwise_and(0xffff).to(torch::kDouble) * q.scale + q.min;
  } else if (stored == "uint8") {
    out = raw.to(torch::kDouble) * q.scale + q.min;
  } else {
    out = raw;
  }
  if (dtype == "float32")
    out = out.to(torch::kFloat);
  else if (dtype == "int32")
    out = (stored == "int32" ? out : out.round()).to(torch::kInt);
  else
    out = out.to(torch::kBool);
  return out.reshape(shape).contiguous();
}

TfjsGraph TfjsGraph::load(const std::string& json_path, c10::Device device) {
  torch::InferenceMode guard;
  auto impl = std::make_shared<Impl>();
  impl->path = json_path;
  impl->device = device;
  const Json model = io::load_json(json_path);
  const std::string& P = json_path;
  MSHAPE_CHECK(
      model.is_object() && model.contains("modelTopology") && model.contains("weightsManifest"), P,
      ": not a TFJS graph model (needs modelTopology and weightsManifest)");
  if (model.contains("format"))
    MSHAPE_CHECK(model.at("format").as_string() == "graph-model", P, ": format '",
                 model.at("format").as_string(), "' is not graph-model");
  const Json& topo = model.at("modelTopology");
  MSHAPE_CHECK(topo.contains("node"), P, ": modelTopology has no 'node' list");

  // Weights: every manifest group's shards concatenated, tensors back to back.
  std::unordered_map<std::string, at::Tensor> weights;
  const std::filesystem::path dir = std::filesystem::path(json_path).parent_path();
  for (const auto& group : model.at("weightsManifest").as_array()) {
    std::vector<uint8_t> bytes;
    for (const auto& p : group.at("paths").as_array()) {
      const auto shard = read_file((dir / p.as_string()).string(), P);
      bytes.insert(bytes.end(), shard.begin(), shard.end());
    }
    size_t offset = 0;
    for (const auto& w : group.at("weights").as_array()) {
      const std::string name = w.at("name").as_string();
      const std::string ctx = str_cat(P, ": weight '", name, "'");
      std::vector<int64_t> shape;
      for (const auto& d : w.at("shape").as_array()) shape.push_back(d.as_int());
      TfjsQuantization q;
      if (w.contains("quantization")) {
        const Json& qj = w.at("quantization");
        q.dtype = qj.at("dtype").as_string();
        if (qj.contains("scale")) q.scale = qj.at("scale").as_number();
        if (qj.contains("min")) q.min = qj.at("min").as_number();
      }
      const std::string dtype = w.at("dtype").as_string();
      const std::string stored = q.dtype.empty() ? dtype : q.dtype;
      const size_t elem = (stored == "bool" || stored == "uint8")       ? 1
                          : (stored == "float16" || stored == "uint16") ? 2
                                                                        : 4;
      int64_t numel = 1;
      for (int64_t d : shape) numel *= std::max<int64_t>(d, 0);
      const size_t n = size_t(numel) * elem;
      MSHAPE_CHECK(offset + n <= bytes.size(), ctx, ": weight data truncated (needs ", offset + n,
                   " bytes, shards hold ", bytes.size(), ")");
      weights[name] = decode_tfjs_weight(bytes.data() + offset, n, dtype, shape, q, ctx);
      offset += n;
    }
    if (offset != bytes.size())
      spdlog::warn("{}: {} trailing bytes after the last weight of a group", P,
                   bytes.size() - offset);
  }

  // Nodes, then a topological order (Kahn) over data and control inputs.
  const auto& jnodes = topo.at("node").as_array();
  std::vector<Node> raw(jnodes.size());
  std::unordered_map<std::string, int> raw_index;
  std::vector<std::vector<std::string>> raw_inputs(jnodes.size());
  for (size_t i = 0; i < jnodes.size(); ++i) {
    const Json& j = jnodes[i];
    Node& n = raw[i];
    n.name = j.at("name").as_string();
    n.op_name = j.at("op").as_string();
    const std::string W = str_cat(P, ": node '", n.name, "'");
    MSHAPE_CHECK(raw_index.emplace(n.name, int(i)).second, W, ": duplicate node name");
    const auto it = op_table().find(n.op_name);
    MSHAPE_CHECK(it != op_table().end(), W, ": unsupported op '", n.op_name, "'");
    n.op = it->second;
    if (j.contains("input"))
      for (const auto& s : j.at("input").as_array()) raw_inputs[i].push_back(s.as_string());
    Attrs a{j.contains("attr") ? &j.at("attr") : nullptr, W};
    const std::string fmt = a.s("data_format", "NHWC");
    MSHAPE_CHECK(fmt == "NHWC", W, ": data_format ", fmt, " is not supported (NHWC only)");
    const auto strides = a.ints("strides");
    if (strides.size() == 4) n.stride_h = strides[1], n.stride_w = strides[2];
    const auto dil = a.ints("dilations");
    if (dil.size() == 4) n.dilation_h = dil[1], n.dilation_w = dil[2];
    const auto ks = a.ints("ksize");
    if (ks.size() == 4) n.ksize_h = ks[1], n.ksize_w = ks[2];
    const std::string pad = a.s("padding", "VALID");
    if (pad == "SAME")
      n.padding = Padding::kSame;
    else if (pad == "VALID")
      n.padding = Padding::kValid;
    else if (pad == "EXPLICIT") {
      n.padding = Padding::kExplicit;
      n.explicit_pads = a.ints("explicit_paddings");
      MSHAPE_CHECK(n.explicit_pads.size() == 8, W, ": EXPLICIT padding needs 8 explicit_paddings");
    } else {
      fail(W, ": unsupported padding '", pad, "'");
    }
    const auto fused = a.strs("fused_ops");
    if (!fused.empty()) {
      MSHAPE_CHECK(fused[0] == "BiasAdd", W, ": fused op '", fused[0], "' is not supported");
      n.has_bias = true;
      MSHAPE_CHECK(fused.size() <= 2, W, ": more than two fused ops are not supported");
      if (fused.size() == 2) {
        const std::string& f = fused[1];
        if (f == "Relu")
          n.act = Act::kRelu;
        else if (f == "Relu6")
          n.act = Act::kRelu6;
        else if (f == "Sigmoid")
          n.act = Act::kSigmoid;
        else if (f == "Elu")
          n.act = Act::kElu;
        else if (f == "LeakyRelu")
          n.act = Act::kLeakyRelu, n.alpha = a.f("leakyrelu_alpha", 0.2);
        else
          fail(W, ": fused op '", f, "' is not supported");
      }
    }
    n.align_corners = a.b("align_corners", false);
    n.half_pixel_centers = a.b("half_pixel_centers", false);
    n.axis = a.i("axis", 0);
    n.num = a.i("num", 0);
    n.squeeze_dims = a.ints("squeeze_dims");
    if (n.op == Op::kCast) n.dst_type = tf_dtype(a.type("DstT", "DT_FLOAT"), W);
    if (n.op == Op::kArgMax) n.dst_type = tf_dtype(a.type("output_type", "DT_INT64"), W);
    if (n.op == Op::kPlaceholder) {
      n.placeholder_dtype = a.type("dtype", "DT_FLOAT");
      tf_dtype(n.placeholder_dtype, W);
      if (const Json* s = a.get("shape"); s && s->contains("shape"))
        n.placeholder_shape = json_shape(s->at("shape"), W);
    }
    if (n.op == Op::kConst) {
      const auto w = weights.find(n.name);
      MSHAPE_CHECK(w != weights.end(), W, ": Const has no entry in the weightsManifest");
      n.values = {w->second.to(device)};
      n.is_const = true;
    }
  }
  std::vector<int> indegree(raw.size(), 0);
  std::vector<std::vector<int>> consumers(raw.size());
  for (size_t i = 0; i < raw.size(); ++i)
    for (const auto& s : raw_inputs[i]) {
      std::string name = s[0] == '^' ? s.substr(1) : s;
      const auto colon = name.rfind(':');
      if (colon != std::string::npos && colon + 1 < name.size() &&
          std::all_of(name.begin() + colon + 1, name.end(), ::isdigit))
        name = name.substr(0, colon);
      const auto it = raw_index.find(name);
      MSHAPE_CHECK(it != raw_index.end(), P, ": node '", raw[i].name, "': input '", s,
                   "' names no node");
      ++indegree[i];
      consumers[it->second].push_back(int(i));
    }
  std::vector<int> order, ready;
  for (size_t i = 0; i < raw.size(); ++i)
    if (!indegree[i]) ready.push_back(int(i));
  std::reverse(ready.begin(), ready.end());
  while (!ready.empty()) {
    const int i = ready.back();
    ready.pop_back();
    order.push_back(i);
    for (int c : consumers[i])
      if (--indegree[c] == 0) ready.push_back(c);
  }
  MSHAPE_CHECK(order.size() == raw.size(), P, ": the graph has a cycle");
  for (int i : order) {
    impl->index[raw[i].name] = int(impl->nodes.size());
    impl->nodes.push_back(std::move(raw[i]));
  }
  for (size_t k = 0; k < order.size(); ++k) {
    Node& n = impl->nodes[k];
    for (const auto& s : raw_inputs[order[k]])
      if (s[0] != '^') n.inputs.push_back(impl->parse_ref(s, impl->where(n)));
  }

  // Fold constant sub-graphs; convert constant filters to torch layout.
  for (Node& n : impl->nodes) {
    if (n.op == Op::kConst || n.op == Op::kPlaceholder) continue;
    bool all_const = !n.inputs.empty();
    for (const auto& r : n.inputs) all_const = all_const && impl->nodes[r.node].is_const;
    auto const_input = [&](size_t k) -> const at::Tensor* {
      if (k >= n.inputs.size() || !impl->nodes[n.inputs[k].node].is_const) return nullptr;
      const auto& src = impl->nodes[n.inputs[k].node];
      MSHAPE_CHECK(size_t(n.inputs[k].output) < src.values.size(), impl->where(n), ": input ", k,
                   " refers to output ", n.inputs[k].output, " of '", src.name, "'");
      return &src.values[n.inputs[k].output];
    };
    if (all_const) {
      std::vector<at::Tensor> in;
      for (size_t k = 0; k < n.inputs.size(); ++k) in.push_back(*const_input(k));
      n.values = impl->eval_checked(n, in);
      n.is_const = true;
      continue;
    }
    if (n.op == Op::kConv2D || n.op == Op::kDepthwise || n.op == Op::kConvBackpropInput) {
      if (const at::Tensor* f = const_input(1)) {  // the filter is input 1 of all three
        MSHAPE_CHECK(f->dim() == 4, impl->where(n), ": filter must be 4-D, got ", f->dim(), "-D");
        n.weight = n.op == Op::kConv2D      ? conv_filter(*f)
                   : n.op == Op::kDepthwise ? depthwise_filter(*f)
                                            : transpose_filter(*f);
      }
      if (n.has_bias)
        if (const at::Tensor* b = const_input(2)) n.bias = b->to(torch::kFloat).contiguous();
    }
  }
  for (const Node& n : impl->nodes)
    if (n.op == Op::kConst && n.values[0].is_floating_point())
      impl->num_parameters += n.values[0].numel();

  // Signature.
  auto specs = [&](const char* key, std::vector<TfjsTensorSpec>* out) {
    if (!model.contains("signature") || !model.at("signature").contains(key)) return;
    for (const auto& [k, v] : model.at("signature").at(key).as_object()) {
      TfjsTensorSpec s;
      s.name = v.contains("name") ? v.at("name").as_string() : k;
      if (v.contains("dtype")) s.dtype = v.at("dtype").as_string();
      if (v.contains("tensorShape")) s.shape = json_shape(v.at("tensorShape"), P);
      out->push_back(s);
    }
  };
  specs("inputs", &impl->inputs);
  specs("outputs", &impl->outputs);
  for (const auto& s : impl->outputs) impl->parse_ref(s.name, str_cat(P, ": signature output"));
  spdlog::debug("{}: {} nodes, {} parameters", P, impl->nodes.size(), impl->num_parameters);

  TfjsGraph g;
  g.impl_ = std::move(impl);
  return g;
}

const std::string& TfjsGraph::path() const { return impl_->path; }
const std::vector<TfjsTensorSpec>& TfjsGraph::inputs() const { return impl_->inputs; }
const std::vector<TfjsTensorSpec>& TfjsGraph::outputs() const { return impl_->outputs; }
int64_t TfjsGraph::num_parameters() const { return impl_->num_parameters; }

std::vector<at::Tensor> TfjsGraph::run(const std::map<std::string, at::Tensor>& feeds,
                                       const std::vector<std::string>& fetches) const {
  torch::InferenceMode guard;
  const Impl& m = *impl_;
  std::vector<Ref> targets;
  if (fetches.empty()) {
    MSHAPE_CHECK(!m.outputs.empty(), m.path, ": no fetches given and the model has no signature");
    for (const auto& s : m.outputs) targets.push_back(m.parse_ref(s.name, m.path));
  } else {
    for (const auto& f : fetches) targets.push_back(m.parse_ref(f, str_cat(m.path, ": fetch")));
  }
  std::vector<std::vector<at::Tensor>> values(m.nodes.size());
  // Placeholders.
  for (const auto& [name, t] : feeds) {
    const Ref r = m.parse_ref(name, str_cat(m.path, ": feed"));
    const Node& n = m.nodes[r.node];
    MSHAPE_CHECK(n.op == Op::kPlaceholder, m.path, ": feed '", name, "' is not a Placeholder");
    const auto want = tf_dtype(n.placeholder_dtype, m.where(n));
    MSHAPE_CHECK(t.scalar_type() == want, m.path, ": feed '", name, "': expected ",
                 c10::toString(want), ", got ", c10::toString(t.scalar_type()));
    bool shape_ok = n.placeholder_shape.empty() || t.dim() == int64_t(n.placeholder_shape.size());
    for (size_t d = 0; shape_ok && d < n.placeholder_shape.size(); ++d)
      shape_ok = n.placeholder_shape[d] < 0 || n.placeholder_shape[d] == t.size(d);
    if (!shape_ok) {
      std::string want_s;
      for (int64_t d : n.placeholder_shape) want_s += str_cat(want_s.empty() ? "" : ",", d);
      fail(m.path, ": feed '", name, "': expected shape [", want_s, "], got ", t.sizes());
    }
    values[r.node] = {t.to(m.device)};
  }
  const std::vector<int> order = m.schedule(targets);
  // Reference counts so intermediate activations are released early.
  std::vector<int> uses(m.nodes.size(), 0);
  for (int i : order)
    if (!m.nodes[i].is_const)
      for (const auto& r : m.nodes[i].inputs) ++uses[r.node];
  for (const auto& r : targets) ++uses[r.node];

  // MSHAPE_TFJS_PROFILE=1: time per op type, logged at info level.
  static const bool profile = [] {
    const char* e = std::getenv("MSHAPE_TFJS_PROFILE");
    return e && *e && *e != '0';
  }();
  std::map<std::string, double> op_ms;
  std::vector<at::Tensor> in;
  for (int i : order) {
    const Node& n = m.nodes[i];
    if (n.is_const) {
      values[i] = n.values;
      continue;
    }
    if (n.op == Op::kPlaceholder) {
      MSHAPE_CHECK(!values[i].empty(), m.path, ": no feed for placeholder '", n.name, "'");
      continue;
    }
    in.clear();
    for (const auto& r : n.inputs) {
      MSHAPE_CHECK(size_t(r.output) < values[r.node].size(), m.where(n),
                   ": input refers to output ", r.output, " of '", m.nodes[r.node].name,
                   "', which has ", values[r.node].size());
      in.push_back(values[r.node][r.output]);
    }
    for (const auto& r : n.inputs)
      if (--uses[r.node] == 0) values[r.node].clear();
    if (profile) {
      const auto t0 = std::chrono::steady_clock::now();
      values[i] = m.eval_checked(n, in);
      op_ms[n.op_name] +=
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    } else {
      values[i] = m.eval_checked(n, in);
    }
  }
  if (profile)
    for (const auto& [op, ms] : op_ms) spdlog::info("{}: {} {:.2f} ms", m.path, op, ms);
  std::vector<at::Tensor> out;
  for (const auto& r : targets) {
    MSHAPE_CHECK(size_t(r.output) < values[r.node].size(), m.path, ": fetch '",
                 m.nodes[r.node].name, ":", r.output, "' does not exist");
    out.push_back(values[r.node][r.output]);
  }
  return out;
}

}  // namespace mshape::proxy
