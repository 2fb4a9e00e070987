// The executor on small graphs built here, against naive NHWC loops written
// from TensorFlow's definitions (independent of the torch layout changes).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <unistd.h>

#include "core/torch_api.h"

#include "core/error.h"
#include "io/json_file.h"
#include "proxy/tfjs_graph.h"

using namespace mshape;
using namespace mshape::proxy;
using Catch::Matchers::Contains;
using Json = nlohmann::json;

namespace {

namespace fs = std::filesystem;

Json s_attr(const std::string& b64) { return {{"s", b64}}; }
Json ints_attr(std::vector<int> v) {
  Json a = Json::array();
  for (int x : v) a.push_back(std::to_string(x));
  return {{"list", {{"i", a}}}};
}
Json node(const std::string& name, const std::string& op, std::vector<std::string> inputs,
          Json attr = Json::object()) {
  Json n;
  n["name"] = name;
  n["op"] = op;
  if (!inputs.empty()) n["input"] = inputs;
  n["attr"] = attr;
  return n;
}

struct ModelWriter {
  Json nodes = Json::array(), weights = Json::array();
  std::vector<uint8_t> bin;
  void add_bytes(const std::string& name, std::vector<int64_t> shape, const std::string& dtype,
                 const void* data, size_t n, Json quant = Json()) {
    Json w;
    w["name"] = name;
    w["shape"] = shape;
    w["dtype"] = dtype;
    if (!quant.is_null()) w["quantization"] = quant;
    weights.push_back(w);
    const auto* p = static_cast<const uint8_t*>(data);
    bin.insert(bin.end(), p, p + n);
    nodes.push_back(node(name, "Const", {}));
  }
  std::string write(const std::string& dir, const std::string& out, int truncate = 0) {
    fs::create_directories(dir);
    Json m;
    m["format"] = "graph-model";
    m["modelTopology"]["node"] = nodes;
    Json g;
    g["paths"] = {"w.bin"};
    g["weights"] = weights;
    m["weightsManifest"] = Json::array({g});
    m["signature"]["outputs"][out + ":0"]["name"] = out + ":0";
    io::save_json_file(dir + "/model.json", m);
    std::ofstream(dir + "/w.bin", std::ios::binary)
        .write(reinterpret_cast<const char*>(bin.data()), std::streamsize(bin.size() - truncate));
    return dir + "/model.json";
  }
};

// TF SAME padding before, for one axis.
int same_before(int in, int k, int s) {
  const int out = (in + s - 1) / s;
  return std::max((out - 1) * s + k - in, 0) / 2;
}

// Naive NHWC conv, TF SAME, filter HWIO (depthwise: [H,W,C,1]).
at::Tensor naive_conv(const at::Tensor& x, const at::Tensor& f, int s, bool depthwise) {
  const int H = x.size(1), W = x.size(2), C = x.size(3), K = f.size(0);
  const int O = depthwise ? C : f.size(3);
  const int OH = (H + s - 1) / s, OW = (W + s - 1) / s;
  const int pt = same_before(H, K, s), pl = same_before(W, K, s);
  auto y = torch::zeros({1, OH, OW, O});
  auto xa = x.accessor<float, 4>();
  auto fa = f.accessor<float, 4>();
  auto ya = y.accessor<float, 4>();
  for (int i = 0; i < OH; ++i)
    for (int j = 0; j < OW; ++j)
      for (int o = 0; o < O; ++o) {
        double acc = 0;
        for (int a = 0; a < K; ++a)
          for (int b = 0; b < K; ++b) {
            const int r = i * s + a - pt, c = j * s + b - pl;
            if (r < 0 || c < 0 || r >= H || c >= W) continue;
            if (depthwise) {
              acc += xa[0][r][c][o] * fa[a][b][o][0];
            } else {
              for (int ci = 0; ci < C; ++ci) acc += xa[0][r][c][ci] * fa[a][b][ci][o];
            }
          }
        ya[0][i][j][o] = float(acc);
      }
  return y;
}

// Naive half-pixel bilinear resize (TF half_pixel_centers=true).
at::Tensor naive_resize(const at::Tensor& x, int OH, int OW) {
  const int H = x.size(1), W = x.size(2), C = x.size(3);
  auto y = torch::zeros({1, OH, OW, C});
  auto xa = x.accessor<float, 4>();
  auto ya = y.accessor<float, 4>();
  for (int i = 0; i < OH; ++i)
    for (int j = 0; j < OW; ++j) {
      const double fy = (i + 0.5) * H / OH - 0.5, fx = (j + 0.5) * W / OW - 0.5;
      const int y0 = std::max(0, int(std::floor(fy))), x0 = std::max(0, int(std::floor(fx)));
      const int y1 = std::min(H - 1, int(std::ceil(fy))), x1 = std::min(W - 1, int(std::ceil(fx)));
      const double ly = fy - std::floor(fy), lx = fx - std::floor(fx);
      for (int c = 0; c < C; ++c) {
        const double top = xa[0][y0][x0][c] + (xa[0][y0][x1][c] - xa[0][y0][x0][c]) * lx;
        const double bot = xa[0][y1][x0][c] + (xa[0][y1][x1][c] - xa[0][y1][x0][c]) * lx;
        ya[0][i][j][c] = float(top + (bot - top) * ly);
      }
    }
  return y;
}

std::string tmp_dir(const std::string& name) {
  return (fs::temp_directory_path() / ("mshape_tfjs_" + name + "_" + std::to_string(::getpid())))
      .string();
}

}  // namespace

TEST_CASE("decode_tfjs_weight: float16, uint8 affine, int32, bool", "[proxy][tfjs]") {
  const at::Tensor h = torch::tensor({1.5f, -2.0f, 0.333f}).to(torch::kHalf);
  auto a = decode_tfjs_weight(static_cast<const uint8_t*>(h.data_ptr()), 6, "float32", {3},
                              {"float16", 1, 0}, "w");
  CHECK(a.scalar_type() == torch::kFloat);
  CHECK(torch::allclose(a, h.to(torch::kFloat)));
  const uint8_t q[4] = {0, 1, 128, 255};
  auto b = decode_tfjs_weight(q, 4, "float32", {2, 2}, {"uint8", 0.5, -3}, "w");
  CHECK(b.sizes() == torch::IntArrayRef({2, 2}));
  CHECK(b[1][1].item<float>() == Approx(255 * 0.5 - 3));
  CHECK(b[0][1].item<float>() == Approx(-2.5));
  const int32_t iv[2] = {-7, 42};
  auto c = decode_tfjs_weight(reinterpret_cast<const uint8_t*>(iv), 8, "int32", {2}, {}, "w");
  CHECK(c.scalar_type() == torch::kInt);
  CHECK(c[0].item<int>() == -7);
  const uint8_t bv[3] = {1, 0, 1};
  auto d = decode_tfjs_weight(bv, 3, "bool", {3}, {}, "w");
  CHECK(d.scalar_type() == torch::kBool);
  CHECK(d[2].item<bool>());
  CHECK_THROWS_WITH(decode_tfjs_weight(q, 3, "float32", {2, 2}, {"uint8", 1, 0}, "layer/w"),
                    Contains("layer/w") && Contains("expected 4 bytes"));
  CHECK_THROWS_WITH(decode_tfjs_weight(q, 4, "string", {4}, {}, "w"), Contains("dtype"));
}

TEST_CASE("executor: fused conv (uint8 filter), depthwise, resize, against naive TF loops",
          "[proxy][tfjs]") {
  torch::manual_seed(3);
  ModelWriter m;
  // 3x3 conv 2->4, stride 2, SAME on 7x7 (asymmetric pad), uint8-quantised.
  const at::Tensor fq = torch::randint(0, 256, {3, 3, 2, 4}, torch::kUInt8);
  const double scale = 0.01, mn = -1.2;
  m.add_bytes("conv/w", {3, 3, 2, 4}, "float32", fq.data_ptr(), fq.numel(),
              Json{{"dtype", "uint8"}, {"scale", scale}, {"min", mn}});
  const at::Tensor f = fq.to(torch::kDouble).mul(scale).add(mn).to(torch::kFloat);
  const at::Tensor bias_h = (torch::randn({4}) * 0.3).to(torch::kHalf);
  m.add_bytes("conv/b", {4}, "float32", bias_h.data_ptr(), 8, Json{{"dtype", "float16"}});
  const at::Tensor dw = torch::randn({3, 3, 4, 1});
  m.add_bytes("dw/w", {3, 3, 4, 1}, "float32", dw.data_ptr(), dw.numel() * 4);
  const int32_t size[2] = {9, 7};
  m.add_bytes("size", {2}, "int32", size, 8);
  const Json conv_attr{{"strides", ints_attr({1, 2, 2, 1})},
                       {"padding", s_attr("U0FNRQ==")},
                       {"data_format", s_attr("TkhXQw==")},
                       {"fused_ops", {{"list", {{"s", {"Qmlhc0FkZA==", "UmVsdTY="}}}}}}};
  const Json dw_attr{{"strides", ints_attr({1, 1, 1, 1})}, {"padding", s_attr("U0FNRQ==")}};
  Json ph = node("x", "Placeholder", {});
  ph["attr"]["dtype"]["type"] = "DT_FLOAT";
  m.nodes.push_back(ph);
  m.nodes.push_back(node("resize", "ResizeBilinear", {"dw", "size"},
                         Json{{"half_pixel_centers", {{"b", true}}}}));
  m.nodes.push_back(node("conv", "_FusedConv2D", {"x", "conv/w", "conv/b"}, conv_attr));
  m.nodes.push_back(node("dw", "DepthwiseConv2dNative", {"conv:0", "dw/w", "^x"}, dw_attr));
  const std::string dir = tmp_dir("ok");
  const auto g = TfjsGraph::load(m.write(dir, "resize"));

  const at::Tensor x = torch::randn({1, 7, 7, 2});
  const auto out = g.run({{"x", x}});
  const at::Tensor c = (naive_conv(x, f, 2, false) + bias_h.to(torch::kFloat)).clamp(0, 6);
  const at::Tensor want = naive_resize(naive_conv(c, dw, 1, true), 9, 7);
  REQUIRE(out.at(0).sizes() == torch::IntArrayRef({1, 9, 7, 4}));
  CHECK((out[0] - want).abs().max().item<float>() < 1e-5f);
  // Intermediate fetches by "node:k".
  const auto mid = g.run({{"x:0", x}}, {"conv:0"});
  CHECK((mid.at(0) - c).abs().max().item<float>() < 1e-5f);
  // Feeds are checked.
  CHECK_THROWS_WITH(g.run({{"x", x.to(torch::kInt)}}), Contains("expected Float"));
  CHECK_THROWS_WITH(g.run({}), Contains("no feed for placeholder 'x'"));
  fs::remove_all(dir);
}

TEST_CASE("executor: Pad puts TF's (before, after) zeros on each NHWC axis", "[proxy][tfjs]") {
  ModelWriter m;
  // BlazePose's ZeroPadding2D: [[0,0],[1,2],[0,1],[0,0]].
  const int32_t pads[8] = {0, 0, 1, 2, 0, 1, 0, 0};
  m.add_bytes("pads", {4, 2}, "int32", pads, sizeof(pads));
  Json ph = node("x", "Placeholder", {});
  ph["attr"]["dtype"]["type"] = "DT_FLOAT";
  m.nodes.push_back(ph);
  m.nodes.push_back(node("pad", "Pad", {"x", "pads"}));
  const std::string dir = tmp_dir("pad");
  const auto g = TfjsGraph::load(m.write(dir, "pad"));
  const at::Tensor x = torch::randn({1, 3, 4, 2});
  const auto out = g.run({{"x", x}});
  REQUIRE(out.at(0).sizes() == torch::IntArrayRef({1, 6, 5, 2}));
  auto xa = x.accessor<float, 4>();
  auto ya = out[0].accessor<float, 4>();
  int mismatches = 0;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 5; ++j)
      for (int c = 0; c < 2; ++c) {
        const int r = i - 1, q = j;  // one row before, none to the left
        const float want = (r >= 0 && r < 3 && q < 4) ? xa[0][r][q][c] : 0.f;
        mismatches += ya[0][i][j][c] != want;
      }
  CHECK(mismatches == 0);
  fs::remove_all(dir);
}

TEST_CASE("executor: clear load errors", "[proxy][tfjs]") {
  const std::string dir = tmp_dir("bad");
  {
    ModelWriter m;
    m.nodes.push_back(node("x", "Placeholder", {}));
    m.nodes.push_back(node("strange", "FancyOp", {"x"}));
    const std::string path = m.write(dir, "strange");
    CHECK_THROWS_WITH(TfjsGraph::load(path), Contains(path) && Contains("node 'strange'") &&
                                                 Contains("unsupported op 'FancyOp'"));
  }
  {
    ModelWriter m;
    const float w[4] = {1, 2, 3, 4};
    m.add_bytes("w", {4}, "float32", w, 16);
    m.nodes.push_back(node("y", "Identity", {"w"}));
    const std::string path = m.write(dir, "y", 4);
    CHECK_THROWS_WITH(TfjsGraph::load(path), Contains("weight 'w'") && Contains("truncated"));
  }
  {
    ModelWriter m;
    m.nodes.push_back(node("y", "Identity", {"nowhere:0"}));
    CHECK_THROWS_WITH(TfjsGraph::load(m.write(dir, "y")),
                      Contains("node 'y'") && Contains("'nowhere:0' names no node"));
  }
  CHECK_THROWS_WITH(TfjsGraph::load(dir + "/absent.json"), Contains("absent.json"));
  fs::remove_all(dir);
}
