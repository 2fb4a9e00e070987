// The TFJS graph loader: model.json (modelTopology + weightsManifest) and its
// binary shards -> TfjsGraph::Impl's node list, topologically sorted, with
// constant sub-graphs folded and constant filters in torch layout. The only
// part of the executor that reads JSON.
#include "core/torch_api.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>

#include "core/error.h"
#include "io/json_file.h"
#include "proxy/tfjs_internal.h"

namespace mshape::proxy {

namespace tfjs {

using Json = nlohmann::json;

namespace {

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

// TFJS writes int64 attributes as strings ("i": "3"), int32 ones as numbers.
int64_t json_int(const Json& v, const std::string& where) {
  if (v.is_number()) return io::json_int(v);
  MSHAPE_CHECK(v.is_string(), where, ": expected an integer attribute");
  const std::string& text = v.get_ref<const std::string&>();
  try {
    size_t used = 0;
    const int64_t x = std::stoll(text, &used);
    MSHAPE_CHECK(used == text.size(), where, ": bad integer '", text, "'");
    return x;
  } catch (const std::logic_error&) {
    fail(where, ": bad integer '", text, "'");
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
    return a && a->contains("f") ? io::json_number(a->at("f")) : fallback;
  }
  bool b(const std::string& key, bool fallback) const {
    const Json* a = get(key);
    return a && a->contains("b") ? a->at("b").get<bool>() : fallback;
  }
  std::string s(const std::string& key, const std::string& fallback) const {
    const Json* a = get(key);
    return a && a->contains("s") ? base64_decode(a->at("s").get<std::string>(), ctx(key))
                                 : fallback;
  }
  std::string type(const std::string& key, const std::string& fallback) const {
    const Json* a = get(key);
    return a && a->contains("type") ? a->at("type").get<std::string>() : fallback;
  }
  std::vector<int64_t> ints(const std::string& key) const {
    std::vector<int64_t> out;
    const Json* a = get(key);
    if (a && a->contains("list") && a->at("list").contains("i"))
      for (const auto& v : io::json_array(a->at("list").at("i")))
        out.push_back(json_int(v, ctx(key)));
    return out;
  }
  std::vector<std::string> strs(const std::string& key) const {
    std::vector<std::string> out;
    const Json* a = get(key);
    if (a && a->contains("list") && a->at("list").contains("s"))
      for (const auto& v : io::json_array(a->at("list").at("s")))
        out.push_back(base64_decode(v.get<std::string>(), ctx(key)));
    return out;
  }
};

std::vector<int64_t> json_shape(const Json& shape, const std::string& where) {
  std::vector<int64_t> out;
  if (shape.contains("dim"))
    for (const auto& d : io::json_array(shape.at("dim")))
      out.push_back(d.contains("size") ? json_int(d.at("size"), where) : -1);
  return out;
}

std::vector<uint8_t> read_file(const std::string& path, const std::string& ctx) {
  std::ifstream f(path, std::ios::binary);
  MSHAPE_CHECK(f, ctx, ": cannot open weight shard ", path);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(f), {});
}

}  // namespace

c10::ScalarType tf_dtype(const std::string& t, const std::string& where) {
  if (t == "DT_FLOAT" || t == "DT_HALF" || t == "DT_DOUBLE") return torch::kFloat;
  if (t == "DT_INT32") return torch::kInt;
  if (t == "DT_INT64") return torch::kLong;
  if (t == "DT_BOOL") return torch::kBool;
  if (t == "DT_UINT8") return torch::kByte;
  fail(where, ": unsupported dtype ", t);
}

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
      {"Pad", Op::kPad},
      {"Pack", Op::kPack},
      {"Unpack", Op::kUnpack},
      {"ConcatV2", Op::kConcatV2},
  };
  return t;
}

}  // namespace tfjs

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

namespace tfjs {

namespace {

// Every weightsManifest group's shards concatenated, tensors back to back.
std::unordered_map<std::string, at::Tensor> read_weights(const Json& model,
                                                         const std::string& json_path) {
  const std::string& P = json_path;
  std::unordered_map<std::string, at::Tensor> weights;
  const std::filesystem::path dir = std::filesystem::path(json_path).parent_path();
  for (const auto& group : io::json_array(model.at("weightsManifest"))) {
    std::vector<uint8_t> bytes;
    for (const auto& p : io::json_array(group.at("paths"))) {
      const auto shard = read_file((dir / p.get<std::string>()).string(), P);
      bytes.insert(bytes.end(), shard.begin(), shard.end());
    }
    size_t offset = 0;
    for (const auto& w : io::json_array(group.at("weights"))) {
      const std::string name = w.at("name").get<std::string>();
      const std::string ctx = str_cat(P, ": weight '", name, "'");
      std::vector<int64_t> shape;
      for (const auto& d : io::json_array(w.at("shape"))) shape.push_back(io::json_int(d));
      TfjsQuantization q;
      if (w.contains("quantization")) {
        const Json& qj = w.at("quantization");
        q.dtype = qj.at("dtype").get<std::string>();
        if (qj.contains("scale")) q.scale = io::json_number(qj.at("scale"));
        if (qj.contains("min")) q.min = io::json_number(qj.at("min"));
      }
      const std::string dtype = w.at("dtype").get<std::string>();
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
  return weights;
}

// fused_ops of _FusedConv2D / FusedDepthwiseConv2dNative: BiasAdd, then at
// most one activation. `W` = "file: node 'name'".
void parse_fused_ops(const Attrs& a, const std::string& W, Node& n) {
  const auto fused = a.strs("fused_ops");
  if (fused.empty()) return;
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

// The attributes the node's op uses (layout, strides, padding, fused ops, ...).
void parse_attrs(const Attrs& a, const std::string& W, Node& n) {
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
  parse_fused_ops(a, W, n);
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
}

// The modelTopology's nodes in file order, their input strings (with "^"
// control inputs) and a name -> position index.
struct RawGraph {
  std::vector<Node> nodes;
  std::vector<std::vector<std::string>> inputs;
  std::unordered_map<std::string, int> index;
};

RawGraph read_nodes(const Json& topo, const std::unordered_map<std::string, at::Tensor>& weights,
                    c10::Device device, const std::string& P) {
  const auto& jnodes = io::json_array(topo.at("node"));
  RawGraph g;
  g.nodes.resize(jnodes.size());
  g.inputs.resize(jnodes.size());
  for (size_t i = 0; i < jnodes.size(); ++i) {
    const Json& j = jnodes[i];
    Node& n = g.nodes[i];
    n.name = j.at("name").get<std::string>();
    n.op_name = j.at("op").get<std::string>();
    const std::string W = str_cat(P, ": node '", n.name, "'");
    MSHAPE_CHECK(g.index.emplace(n.name, int(i)).second, W, ": duplicate node name");
    const auto it = op_table().find(n.op_name);
    MSHAPE_CHECK(it != op_table().end(), W, ": unsupported op '", n.op_name, "'");
    n.op = it->second;
    if (j.contains("input"))
      for (const auto& s : io::json_array(j.at("input")))
        g.inputs[i].push_back(s.get<std::string>());
    parse_attrs(Attrs{j.contains("attr") ? &j.at("attr") : nullptr, W}, W, n);
    if (n.op == Op::kConst) {
      const auto w = weights.find(n.name);
      MSHAPE_CHECK(w != weights.end(), W, ": Const has no entry in the weightsManifest");
      n.values = {w->second.to(device)};
      n.is_const = true;
    }
  }
  return g;
}

// A topological order (Kahn, ties in file order) over data and control inputs.
std::vector<int> topological_order(const RawGraph& g, const std::string& P) {
  std::vector<int> indegree(g.nodes.size(), 0);
  std::vector<std::vector<int>> consumers(g.nodes.size());
  for (size_t i = 0; i < g.nodes.size(); ++i)
    for (const auto& s : g.inputs[i]) {
      std::string name = s[0] == '^' ? s.substr(1) : s;
      const auto colon = name.rfind(':');
      if (colon != std::string::npos && colon + 1 < name.size() &&
          std::all_of(name.begin() + colon + 1, name.end(), ::isdigit))
        name = name.substr(0, colon);
      const auto it = g.index.find(name);
      MSHAPE_CHECK(it != g.index.end(), P, ": node '", g.nodes[i].name, "': input '", s,
                   "' names no node");
      ++indegree[i];
      consumers[it->second].push_back(int(i));
    }
  std::vector<int> order, ready;
  for (size_t i = 0; i < g.nodes.size(); ++i)
    if (!indegree[i]) ready.push_back(int(i));
  std::reverse(ready.begin(), ready.end());
  while (!ready.empty()) {
    const int i = ready.back();
    ready.pop_back();
    order.push_back(i);
    for (int c : consumers[i])
      if (--indegree[c] == 0) ready.push_back(c);
  }
  MSHAPE_CHECK(order.size() == g.nodes.size(), P, ": the graph has a cycle");
  return order;
}

// Moves the nodes into `impl` in `order` and resolves their data inputs
// (control inputs dropped).
void place_nodes(RawGraph& g, const std::vector<int>& order, TfjsGraph::Impl& impl) {
  for (int i : order) {
    impl.index[g.nodes[i].name] = int(impl.nodes.size());
    impl.nodes.push_back(std::move(g.nodes[i]));
  }
  for (size_t k = 0; k < order.size(); ++k) {
    Node& n = impl.nodes[k];
    for (const auto& s : g.inputs[order[k]])
      if (s[0] != '^') n.inputs.push_back(impl.parse_ref(s, impl.where(n)));
  }
}

// Folds constant sub-graphs and converts constant filters to torch layout.
void fold_constants(TfjsGraph::Impl& impl) {
  for (Node& n : impl.nodes) {
    if (n.op == Op::kConst || n.op == Op::kPlaceholder) continue;
    bool all_const = !n.inputs.empty();
    for (const auto& r : n.inputs) all_const = all_const && impl.nodes[r.node].is_const;
    auto const_input = [&](size_t k) -> const at::Tensor* {
      if (k >= n.inputs.size() || !impl.nodes[n.inputs[k].node].is_const) return nullptr;
      const auto& src = impl.nodes[n.inputs[k].node];
      MSHAPE_CHECK(size_t(n.inputs[k].output) < src.values.size(), impl.where(n), ": input ", k,
                   " refers to output ", n.inputs[k].output, " of '", src.name, "'");
      return &src.values[n.inputs[k].output];
    };
    if (all_const) {
      std::vector<at::Tensor> in;
      for (size_t k = 0; k < n.inputs.size(); ++k) in.push_back(*const_input(k));
      n.values = impl.eval_checked(n, in);
      n.is_const = true;
      continue;
    }
    if (n.op == Op::kConv2D || n.op == Op::kDepthwise || n.op == Op::kConvBackpropInput) {
      if (const at::Tensor* f = const_input(1)) {  // the filter is input 1 of all three
        MSHAPE_CHECK(f->dim() == 4, impl.where(n), ": filter must be 4-D, got ", f->dim(), "-D");
        n.weight = n.op == Op::kConv2D      ? conv_filter(*f)
                   : n.op == Op::kDepthwise ? depthwise_filter(*f)
                                            : transpose_filter(*f);
      }
      if (n.has_bias)
        if (const at::Tensor* b = const_input(2)) n.bias = b->to(torch::kFloat).contiguous();
    }
  }
  for (const Node& n : impl.nodes)
    if (n.op == Op::kConst && n.values[0].is_floating_point())
      impl.num_parameters += n.values[0].numel();
}

// The model's "signature" inputs and outputs; every output must name a node.
void read_signature(const Json& model, TfjsGraph::Impl& impl) {
  const std::string& P = impl.path;
  auto specs = [&](const char* key, std::vector<TfjsTensorSpec>* out) {
    if (!model.contains("signature") || !model.at("signature").contains(key)) return;
    for (const auto& [k, v] : io::json_object(model.at("signature").at(key)).items()) {
      TfjsTensorSpec s;
      s.name = v.contains("name") ? v.at("name").get<std::string>() : k;
      if (v.contains("dtype")) s.dtype = v.at("dtype").get<std::string>();
      if (v.contains("tensorShape")) s.shape = json_shape(v.at("tensorShape"), P);
      out->push_back(s);
    }
  };
  specs("inputs", &impl.inputs);
  specs("outputs", &impl.outputs);
  for (const auto& s : impl.outputs) impl.parse_ref(s.name, str_cat(P, ": signature output"));
}

}  // namespace

}  // namespace tfjs

TfjsGraph TfjsGraph::load(const std::string& json_path, c10::Device device) {
  using namespace tfjs;
  torch::InferenceMode guard;
  auto impl = std::make_shared<Impl>();
  impl->path = json_path;
  impl->device = device;
  const Json model = io::load_json_file(json_path);
  const std::string& P = json_path;
  MSHAPE_CHECK(
      model.is_object() && model.contains("modelTopology") && model.contains("weightsManifest"), P,
      ": not a TFJS graph model (needs modelTopology and weightsManifest)");
  // A key or type error anywhere below names the file (json_error).
  try {
    if (model.contains("format"))
      MSHAPE_CHECK(model.at("format").get<std::string>() == "graph-model", P, ": format '",
                   model.at("format").get<std::string>(), "' is not graph-model");
    const Json& topo = model.at("modelTopology");
    MSHAPE_CHECK(topo.contains("node"), P, ": modelTopology has no 'node' list");

    const auto weights = read_weights(model, json_path);
    RawGraph raw = read_nodes(topo, weights, device, P);
    place_nodes(raw, topological_order(raw, P), *impl);
    fold_constants(*impl);
    read_signature(model, *impl);
  } catch (const nlohmann::json::exception& e) {
    io::json_error(P, e);
  }
  spdlog::debug("{}: {} nodes, {} parameters", P, impl->nodes.size(), impl->num_parameters);

  TfjsGraph g;
  g.impl_ = std::move(impl);
  return g;
}

}  // namespace mshape::proxy
