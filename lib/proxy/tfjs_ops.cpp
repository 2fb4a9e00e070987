// The op kernels of the TFJS executor: TensorFlow semantics on torch ops
// (see proxy/tfjs_graph.h for the padding, filter and resize rules).
#include "core/torch_api.h"

#include <algorithm>
#include <limits>

#include "core/error.h"
#include "proxy/tfjs_internal.h"

namespace mshape::proxy::tfjs {

namespace {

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

}  // namespace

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

namespace {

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

void need(const std::vector<at::Tensor>& in, size_t k) {
  MSHAPE_CHECK(in.size() >= k, "expected ", k, " inputs, got ", in.size());
}

// Convolutions, pooling and resizing: the ops with spatial attributes.
std::vector<at::Tensor> eval_spatial(const Node& n, const std::vector<at::Tensor>& in) {
  switch (n.op) {
    case Op::kConv2D: {
      need(in, n.has_bias ? 3 : 2);
      const at::Tensor w = n.weight.defined() ? n.weight : conv_filter(in[1]);
      const at::Tensor b =
          n.has_bias ? (n.bias.defined() ? n.bias : in[2].to(torch::kFloat)) : at::Tensor();
      return {run_conv(n, in[0], w, b, 1)};
    }
    case Op::kDepthwise: {
      need(in, n.has_bias ? 3 : 2);
      const at::Tensor w = n.weight.defined() ? n.weight : depthwise_filter(in[1]);
      const at::Tensor b =
          n.has_bias ? (n.bias.defined() ? n.bias : in[2].to(torch::kFloat)) : at::Tensor();
      return {run_conv(n, in[0], w, b, in[0].size(3))};
    }
    case Op::kConvBackpropInput: {
      need(in, 3);
      const at::Tensor w = n.weight.defined() ? n.weight : transpose_filter(in[1]);
      return {run_conv_transpose(n, int_values(in[0]), in[2], w)};
    }
    case Op::kAvgPool:
      need(in, 1);
      return {run_pool(n, in[0], false)};
    case Op::kMaxPool:
      need(in, 1);
      return {run_pool(n, in[0], true)};
    case Op::kResizeBilinear: {
      need(in, 2);
      const auto size = int_values(in[1]);
      MSHAPE_CHECK(in[0].dim() == 4 && size.size() == 2, "expected 4-D NHWC input and size[2]");
      const at::Tensor x = in[0].to(torch::kFloat);
      if (!n.align_corners && !n.half_pixel_centers) return {resize_legacy(x, size[0], size[1])};
      // half_pixel_centers == torch's align_corners=false mapping.
      const at::Tensor y =
          at::upsample_bilinear2d(x.permute({0, 3, 1, 2}), size, n.align_corners);
      return {y.permute({0, 2, 3, 1})};
    }
    default:
      break;
  }
  fail("internal: ", n.op_name, " is not a spatial op");
}

// Element-wise arithmetic and activations.
std::vector<at::Tensor> eval_elementwise(const Node& n, const std::vector<at::Tensor>& in) {
  switch (n.op) {
    case Op::kAdd:
      need(in, 2);
      return {in[0] + in[1]};
    case Op::kAddN: {
      need(in, 1);
      at::Tensor s = in[0].clone();
      for (size_t i = 1; i < in.size(); ++i) s.add_(in[i]);
      return {s};
    }
    case Op::kSub:
      need(in, 2);
      return {in[0] - in[1]};
    case Op::kMul:
      need(in, 2);
      return {in[0] * in[1]};
    case Op::kRealDiv:
      need(in, 2);
      return {in[0] / in[1]};
    case Op::kFloorDiv:
      need(in, 2);
      return {torch::div(in[0], in[1], "floor")};
    case Op::kMaximum:
      need(in, 2);
      return {torch::maximum(in[0], in[1])};
    case Op::kMinimum:
      need(in, 2);
      return {torch::minimum(in[0], in[1])};
    case Op::kSquaredDifference: {
      need(in, 2);
      const at::Tensor d = in[0] - in[1];
      return {d * d};
    }
    case Op::kSqrt:
      need(in, 1);
      return {in[0].sqrt()};
    case Op::kRsqrt:
      need(in, 1);
      return {in[0].rsqrt()};
    case Op::kSigmoid:
      need(in, 1);
      return {in[0].sigmoid()};
    case Op::kTanh:
      need(in, 1);
      return {in[0].tanh()};
    case Op::kRelu:
      need(in, 1);
      return {in[0].relu()};
    case Op::kRelu6:
      need(in, 1);
      return {in[0].clamp(0, 6)};
    case Op::kBiasAdd:
      need(in, 2);
      return {in[0] + in[1]};
    default:
      break;
  }
  fail("internal: ", n.op_name, " is not an element-wise op");
}

// Shape, index and type ops.
std::vector<at::Tensor> eval_structural(const Node& n, const std::vector<at::Tensor>& in) {
  switch (n.op) {
    case Op::kIdentity:
      need(in, 1);
      return {in[0]};
    case Op::kArgMax: {
      need(in, 2);
      const int64_t dim = norm_axis(int_values(in[1]).at(0), in[0].dim());
      return {in[0].argmax(dim).to(n.dst_type)};
    }
    case Op::kGatherNd:
      need(in, 2);
      return {gather_nd(in[0], in[1])};
    case Op::kCast:
      need(in, 1);
      return {in[0].to(n.dst_type)};
    case Op::kReshape:
      need(in, 2);
      return {in[0].reshape(int_values(in[1]))};
    case Op::kExpandDims: {
      need(in, 2);
      return {in[0].unsqueeze(norm_axis(int_values(in[1]).at(0), in[0].dim() + 1))};
    }
    case Op::kSqueeze: {
      need(in, 1);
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
    case Op::kPad: {
      // TF Pad: paddings [rank,2] (before, after) per axis, zeros (BlazePose's
      // ZeroPadding2D layers). torch's constant_pad_nd lists the last axis first.
      need(in, 2);
      const auto p = int_values(in[1]);
      const int64_t rank = in[0].dim();
      MSHAPE_CHECK(static_cast<int64_t>(p.size()) == 2 * rank, "paddings must be [", rank,
                   ",2], got ", p.size(), " values");
      std::vector<int64_t> pad;
      for (int64_t d = rank - 1; d >= 0; --d) {
        MSHAPE_CHECK(p[2 * d] >= 0 && p[2 * d + 1] >= 0, "negative padding on axis ", d);
        pad.push_back(p[2 * d]);
        pad.push_back(p[2 * d + 1]);
      }
      return {at::constant_pad_nd(in[0], pad, 0)};
    }
    case Op::kPack: {
      need(in, 1);
      return {torch::stack(in, norm_axis(n.axis, in[0].dim() + 1))};
    }
    case Op::kUnpack: {
      need(in, 1);
      auto parts = in[0].unbind(norm_axis(n.axis, in[0].dim()));
      return std::vector<at::Tensor>(parts.begin(), parts.end());
    }
    case Op::kConcatV2: {
      need(in, 2);
      std::vector<at::Tensor> parts(in.begin(), in.end() - 1);
      return {torch::cat(parts, norm_axis(int_values(in.back()).at(0), parts[0].dim()))};
    }
    default:
      break;
  }
  fail("internal: ", n.op_name, " is not a structural op");
}

}  // namespace

std::vector<at::Tensor> eval_node(const Node& n, const std::vector<at::Tensor>& in) {
  // Every Op is listed here (no default), so the compiler flags a new one.
  switch (n.op) {
    case Op::kConst:
    case Op::kPlaceholder:
      break;  // handled by the executor
    case Op::kConv2D:
    case Op::kDepthwise:
    case Op::kConvBackpropInput:
    case Op::kAvgPool:
    case Op::kMaxPool:
    case Op::kResizeBilinear:
      return eval_spatial(n, in);
    case Op::kAdd:
    case Op::kAddN:
    case Op::kSub:
    case Op::kMul:
    case Op::kRealDiv:
    case Op::kFloorDiv:
    case Op::kMaximum:
    case Op::kMinimum:
    case Op::kSquaredDifference:
    case Op::kSqrt:
    case Op::kRsqrt:
    case Op::kSigmoid:
    case Op::kTanh:
    case Op::kRelu:
    case Op::kRelu6:
    case Op::kBiasAdd:
      return eval_elementwise(n, in);
    case Op::kIdentity:
    case Op::kArgMax:
    case Op::kGatherNd:
    case Op::kCast:
    case Op::kReshape:
    case Op::kExpandDims:
    case Op::kSqueeze:
    case Op::kPad:
    case Op::kPack:
    case Op::kUnpack:
    case Op::kConcatV2:
      return eval_structural(n, in);
  }
  fail("internal: no kernel for ", n.op_name);
}

}  // namespace mshape::proxy::tfjs
