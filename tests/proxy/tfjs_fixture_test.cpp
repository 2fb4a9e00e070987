// The executor against outputs of the npm TFJS runtime (wasm backend) on the
// same inputs: tests/fixtures/tfjs, made by scripts/tfjs_reference.mjs.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "core/torch_api.h"
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/detector_models.h"
#include "io/image.h"
#include "io/json_file.h"
#include "proxy/detectors.h"
#include "proxy/tfjs_graph.h"

using namespace mshape;
using namespace mshape::proxy;

namespace {

const std::string kFixtures = std::string(MSHAPE_SOURCE_DIR) + "/tests/fixtures/tfjs";

// The fixture's lightning input: nearest 256 -> 192, source (floor(i*4/3), floor(j*4/3)).
at::Tensor nearest192(const at::Tensor& hwc) {
  const auto idx = (torch::arange(192) * 4).div(3, "floor");
  return hwc.index_select(0, idx).index_select(1, idx).contiguous();
}

double max_keypoint_diff(const at::Tensor& out, const nlohmann::json& ref) {
  REQUIRE(out.sizes() == torch::IntArrayRef({1, 1, 17, 3}));
  const auto a = out.reshape({17, 3});
  double worst = 0;
  for (int j = 0; j < 17; ++j)
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, std::abs(a[j][k].item<double>() - ref.at(j).at(k).get<double>()));
  return worst;
}

}  // namespace

TEST_CASE("TFJS executor matches the tfjs-wasm reference outputs", "[proxy][tfjs]") {
  const std::string dir = test::models_dir();
  if (dir.empty()) return;
  const nlohmann::json ref = io::load_json_file(kFixtures + "/reference.json");
  const auto thunder = TfjsGraph::load(dir + "/movenet-thunder.json");
  const auto lightning = TfjsGraph::load(dir + "/movenet-lightning.json");
  const auto selfie = TfjsGraph::load(dir + "/selfie.json");
  const PersonSegmenter blazepose(dir + "/blazepose-full.json");
  REQUIRE(blazepose.has_presence());
  CHECK(blazepose.resolution() == 256);
  CHECK(thunder.inputs().at(0).name == "input:0");
  CHECK(selfie.outputs().at(0).name == "activation_10:0");
  CHECK(selfie.num_parameters() > 100000);

  for (const auto& entry : ref.at("inputs")) {
    const std::string image = entry.at("image").get<std::string>();
    INFO(image);
    const at::Tensor rgb = io::image_to_tensor(io::load_image_rgb(kFixtures + "/" + image));
    REQUIRE(rgb.sizes() == torch::IntArrayRef({256, 256, 3}));

    const auto t = thunder.run({{"input:0", rgb.to(torch::kInt).unsqueeze(0)}});
    const double dt = max_keypoint_diff(t.at(0), entry.at("thunder"));
    UNSCOPED_INFO("thunder max |diff| " << dt);
    CHECK(dt < 1e-3);

    const auto l = lightning.run({{"input", nearest192(rgb).to(torch::kInt).unsqueeze(0)}});
    const double dl = max_keypoint_diff(l.at(0), entry.at("lightning"));
    UNSCOPED_INFO("lightning max |diff| " << dl);
    CHECK(dl < 1e-3);

    const auto s = selfie.run({{"input_1:0", (rgb.to(torch::kFloat) / 255).unsqueeze(0)}});
    REQUIRE(s.at(0).sizes() == torch::IntArrayRef({1, 256, 256, 1}));
    const cv::Mat m16 =
        cv::imread(kFixtures + "/" + entry.at("selfie").get<std::string>(), cv::IMREAD_UNCHANGED);
    REQUIRE(m16.type() == CV_16UC1);
    const at::Tensor want = torch::from_blob(m16.data, {256, 256}, torch::kInt16)  // uint16 bits
                                .to(torch::kInt)
                                .bitwise_and(0xffff)
                                .to(torch::kFloat) /
                            65535.0f;
    const double ds = (s[0].reshape({256, 256}) - want).abs().max().item<double>();
    UNSCOPED_INFO("selfie max |diff| " << ds);
    CHECK(ds < 1e-3);

    // BlazePose GHUM full through PersonSegmenter (the front end's path):
    // its segmentation output, picked by shape, and its presence score.
    float presence = -1.f;
    const cv::Mat bp = blazepose.segment(io::load_image_rgb(kFixtures + "/" + image), &presence);
    const cv::Mat b16 = cv::imread(kFixtures + "/" + entry.at("blazepose").get<std::string>(),
                                   cv::IMREAD_UNCHANGED);
    REQUIRE(b16.type() == CV_16UC1);
    REQUIRE(bp.type() == CV_32FC1);
    cv::Mat bwant;
    b16.convertTo(bwant, CV_32FC1, 1.0 / 65535.0);
    const double db = cv::norm(bp, bwant, cv::NORM_INF);
    UNSCOPED_INFO("blazepose max |diff| " << db << ", presence " << presence);
    CHECK(db < 1e-3);
    CHECK(std::abs(presence - entry.at("blazepose_presence").get<double>()) < 1e-4);
  }
}
