// Person selection, the files front end (COCO and OpenPose) and the embedded
// front end on the project's own renders.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "core/torch_api.h"
#include <opencv2/imgproc.hpp>

#include <unistd.h>

#include "common/detector_models.h"
#include "io/image.h"
#include "io/json_file.h"
#include "proxy/detectors.h"
#include "proxy/front_end.h"

using namespace mshape;
using namespace mshape::proxy;
using Catch::Matchers::Contains;
using Json = nlohmann::json;
namespace fs = std::filesystem;

namespace {

// A 200x160 mask with a big "person" (filled rectangle + head) and a small
// blob elsewhere; keypoints on the big one.
cv::Mat two_blobs() {
  cv::Mat m = cv::Mat::zeros(160, 200, CV_8UC1);
  cv::rectangle(m, cv::Rect(80, 40, 40, 100), cv::Scalar(255), cv::FILLED);
  cv::circle(m, cv::Point(100, 28), 12, cv::Scalar(255), cv::FILLED);
  cv::rectangle(m, cv::Rect(10, 10, 20, 20), cv::Scalar(255), cv::FILLED);
  return m;
}

std::array<float, 51> body_keypoints(float score) {
  std::array<float, 51> kp{};
  for (int j = 0; j < 17; ++j) {
    kp[3 * j] = 85.0f + (j % 2) * 30.0f;  // x in [85, 115]
    kp[3 * j + 1] = 25.0f + 6.5f * j;     // y in [25, 129]
    kp[3 * j + 2] = score;
  }
  return kp;
}

double silhouette_fraction(const encoding::Proxy& p) {
  double s = 0;
  for (int i = 0; i < p.resolution * p.resolution; ++i) s += p.data[i];
  return s / (p.resolution * p.resolution);
}

std::string tmp_dir(const std::string& name) {
  return (fs::temp_directory_path() / ("mshape_fe_" + name + "_" + std::to_string(::getpid())))
      .string();
}

}  // namespace

TEST_CASE("build_proxy keeps the component with the keypoints and crops around it", "[proxy]") {
  encoding::ProxyEncoding o;
  o.resolution = 64;
  const auto res = build_proxy(two_blobs(), 0.5, body_keypoints(0.9f), 0.2, 4, o, {}, "a.png");
  CHECK(res.mask.at<uint8_t>(20, 20) == 0);  // the small blob is dropped
  CHECK(res.mask.at<uint8_t>(90, 100) == 255);
  CHECK(res.width == 200);
  // Square crop around the person (x 80..120, y 16..140) times 1.2.
  const double side = 124 * 1.2;
  CHECK(res.proxy.crop.scale == Approx(64 / side).epsilon(0.02));
  double u, v;
  res.proxy.crop.apply(100, 78, &u, &v);
  CHECK(u == Approx(32).margin(1.0));
  CHECK(v == Approx(32).margin(1.0));
  CHECK(silhouette_fraction(res.proxy) > 0.15);
  int visible = 0;
  for (auto x : res.proxy.visible) visible += x;
  CHECK(visible == 17);

  // Joint threshold: joints below it get no heatmap.
  auto kp = body_keypoints(0.9f);
  kp[3 * 5 + 2] = 0.01f;
  const auto r2 = build_proxy(two_blobs(), 0.5, kp, 0.2, 4, o, {}, "a.png");
  CHECK(r2.proxy.visible[5] == 0);
  CHECK(r2.proxy.visible[6] == 1);

  CHECK_THROWS_AS(build_proxy(two_blobs(), 0.5, body_keypoints(0.1f), 0.2, 4, o, {}, "dark.png"),
                  NoPersonError);
  CHECK_THROWS_WITH(build_proxy(cv::Mat::zeros(160, 200, CV_8UC1), 0.5, body_keypoints(0.9f), 0.2,
                                4, o, {}, "empty.png"),
                    Contains("empty.png") && Contains("no person found"));
}

TEST_CASE("openpose_to_coco17 maps BODY_25 and COCO-18", "[proxy]") {
  std::vector<double> b25(75, 0.0);
  for (int i = 0; i < 25; ++i) b25[3 * i] = i, b25[3 * i + 1] = 100 + i, b25[3 * i + 2] = 0.5;
  const auto k = openpose_to_coco17(b25, "p.json");
  CHECK(k[0] == 0);        // nose
  CHECK(k[3 * 1] == 16);   // left eye = BODY_25 16
  CHECK(k[3 * 5] == 5);    // left shoulder = BODY_25 5
  CHECK(k[3 * 6] == 2);    // right shoulder = BODY_25 2
  CHECK(k[3 * 16] == 11);  // right ankle = BODY_25 11
  CHECK(k[3 * 16 + 1] == 111);
  std::vector<double> c18(54, 0.0);
  for (int i = 0; i < 18; ++i) c18[3 * i] = i;
  const auto c = openpose_to_coco17(c18, "p.json");
  CHECK(c[3 * 11] == 11);  // left hip = COCO-18 11
  CHECK(c[3 * 12] == 8);   // right hip = COCO-18 8
  CHECK_THROWS_WITH(openpose_to_coco17(std::vector<double>(10), "p.json"),
                    Contains("p.json") && Contains("75"));
}

TEST_CASE("files front end: COCO JSON and OpenPose folders with mask PNGs", "[proxy]") {
  const std::string dir = tmp_dir("files");
  fs::create_directories(dir + "/masks");
  fs::create_directories(dir + "/openpose");
  io::save_png(dir + "/masks/img1.png", two_blobs());
  const auto kp = body_keypoints(1.0f);

  // COCO: two annotations, the bigger one is the person; flags 2 -> confidence 1.
  Json coco;
  coco["images"] = Json::array({{{"id", 7}, {"file_name", "sub/img1.jpg"}}});
  Json big = Json::array(), small = Json::array();
  for (int j = 0; j < 17; ++j) {
    big.push_back(kp[3 * j]), big.push_back(kp[3 * j + 1]), big.push_back(j == 3 ? 0 : 2);
    small.push_back(15 + j % 3), small.push_back(15 + j % 4), small.push_back(2);
  }
  coco["annotations"] =
      Json::array({{{"image_id", 7}, {"keypoints", small}}, {{"image_id", 7}, {"keypoints", big}}});
  io::save_json_file(dir + "/coco.json", coco);

  FrontEndOptions o;
  o.type = mshape::proxy::FrontEndType::kFiles;
  encoding::ProxyEncoding enc;
  enc.resolution = 64;
  o.files.keypoints = dir + "/coco.json";
  o.files.masks = dir + "/masks";
  const cv::Mat photo(160, 200, CV_8UC3, cv::Scalar(90, 90, 90));
  {
    const auto fe = make_front_end(o, enc);
    const auto r = fe->process(photo, "/photos/img1.jpg");
    CHECK(r.keypoints[3 * 3 + 2] == 0.0f);
    CHECK(r.keypoints[3 * 4 + 2] == 1.0f);
    CHECK(r.proxy.visible[3] == 0);
    CHECK(r.proxy.visible[4] == 1);
    CHECK(r.mask.at<uint8_t>(20, 20) == 0);
    CHECK(silhouette_fraction(r.proxy) > 0.15);
    CHECK_THROWS_WITH(fe->process(photo, "other.jpg"), Contains("other.jpg"));
    CHECK_THROWS_WITH(fe->process(cv::Mat(100, 100, CV_8UC3), "img1.jpg"),
                      Contains("is 200x160, the picture 100x100"));
  }
  // OpenPose BODY_25 file for the same picture.
  {
    Json b25 = std::vector<double>(75, 0.0);
    const int to25[17] = {0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11};
    for (int j = 0; j < 17; ++j)
      for (int k = 0; k < 3; ++k) b25[3 * to25[j] + k] = double(kp[3 * j + k]);
    Json op;
    op["people"] = Json::array({{{"pose_keypoints_2d", b25}}});
    io::save_json_file(dir + "/openpose/img1_keypoints.json", op);
    o.files.keypoints = dir + "/openpose";
    const auto fe = make_front_end(o, enc);
    const auto r = fe->process(photo, "img1.png");
    for (int k = 0; k < 51; ++k) CHECK(r.keypoints[k] == Approx(kp[k]));
    CHECK(silhouette_fraction(r.proxy) > 0.15);
  }
  // Key and type errors: one line naming the file (and a wrong type is not converted).
  {
    Json bad = coco;
    bad["images"][0]["file_name"] = 3;
    io::save_json_file(dir + "/bad.json", bad);
    o.files.keypoints = dir + "/bad.json";
    CHECK_THROWS_WITH(make_front_end(o, enc),
                      Contains("bad.json: ") && Contains("type must be string, but is number"));
    bad = coco;
    bad["annotations"][0].erase("image_id");
    io::save_json_file(dir + "/bad.json", bad);
    CHECK_THROWS_WITH(make_front_end(o, enc),
                      Contains("bad.json: ") && Contains("key 'image_id' not found"));
    bad = coco;
    bad["annotations"][1]["keypoints"][4] = true;
    io::save_json_file(dir + "/bad.json", bad);
    CHECK_THROWS_WITH(make_front_end(o, enc),
                      Contains("bad.json: ") && Contains("must be number, but is boolean"));
    bad = coco;
    bad["images"][0]["id"] = 7.5;
    io::save_json_file(dir + "/bad.json", bad);
    CHECK_THROWS_WITH(make_front_end(o, enc),
                      Contains("bad.json: ") && Contains("must be an integer, but is 7.5"));
    Json op;
    op["people"] = Json::array({{{"pose_keypoints_2d", "none"}}});
    io::save_json_file(dir + "/openpose/img1_keypoints.json", op);
    o.files.keypoints = dir + "/openpose";
    const auto fe = make_front_end(o, enc);
    CHECK_THROWS_WITH(fe->process(photo, "img1.png"), Contains("img1_keypoints.json: ") &&
                                                          Contains("must be array, but is string"));
  }
  o.files.masks = dir + "/absent";
  CHECK_THROWS_WITH(make_front_end(o, enc), Contains("absent"));
  fs::remove_all(dir);
}

TEST_CASE("embedded front end finds the rendered person in a non-square picture", "[proxy]") {
  const std::string dir = test::models_dir();
  if (dir.empty()) return;
  FrontEndOptions o;
  o.embedded.models_dir = dir;
  encoding::ProxyEncoding enc;
  enc.resolution = 64;
  const auto fe = make_front_end(o, enc);
  // input_2: T-pose on a colour gradient; widen to 320x256 (non-square).
  const cv::Mat tile =
      io::load_image_rgb(std::string(MSHAPE_SOURCE_DIR) + "/tests/fixtures/tfjs/input_2.png");
  cv::Mat photo;
  cv::copyMakeBorder(tile, photo, 0, 0, 24, 40, cv::BORDER_REPLICATE);
  const auto r = fe->process(photo, "t.png");
  CHECK(r.width == 320);
  CHECK(r.height == 256);
  CHECK(r.probability.size() == photo.size());
  int visible = 0;
  for (auto x : r.proxy.visible) visible += x;
  CHECK(visible >= 15);
  // Nose above the hips above the ankles; the person centred in the crop.
  CHECK(r.keypoints[1] < r.keypoints[3 * 11 + 1]);
  CHECK(r.keypoints[3 * 11 + 1] < r.keypoints[3 * 15 + 1]);
  CHECK(std::abs(r.keypoints[0] - (24 + 128)) < 12);
  const double sil = silhouette_fraction(r.proxy);
  UNSCOPED_INFO("silhouette fraction " << sil);
  CHECK(sil > 0.08);
  CHECK(r.mask.at<uint8_t>(128, 24 + 128) == 255);  // the belly
  CHECK(r.mask.at<uint8_t>(10, 30) == 0);           // the background
  CHECK(r.keypoint_ms > 0);

  // Nobody in a flat grey picture.
  CHECK_THROWS_AS(fe->process(cv::Mat(200, 300, CV_8UC3, cv::Scalar(128, 128, 128)), "g.png"),
                  NoPersonError);
}

TEST_CASE("embedded front end: low scores and detections on the photo's edge stay out of the proxy",
          "[proxy]") {
  const std::string dir = test::models_dir();
  if (dir.empty()) return;
  encoding::ProxyEncoding enc;
  enc.resolution = 64;
  // The T-pose fixture cut just below the hips, as a half-length portrait:
  // MoveNet still places knees and ankles, on or near the bottom edge.
  const cv::Mat tile =
      io::load_image_rgb(std::string(MSHAPE_SOURCE_DIR) + "/tests/fixtures/tfjs/input_2.png");
  FrontEndOptions o;
  o.embedded.models_dir = dir;
  const auto full = make_front_end(o, enc)->process(tile, "full.png");
  const int cut = int(std::lround(full.keypoints[3 * 11 + 1] +
                                  0.35 * (full.keypoints[3 * 13 + 1] - full.keypoints[3 * 11 + 1])));
  REQUIRE(cut > 100);
  REQUIRE(cut < tile.rows);
  const cv::Mat photo = tile(cv::Rect(0, 0, tile.cols, cut)).clone();

  CHECK(o.embedded.score_threshold == 0.3);  // the defaults (docs/detectors.md)
  CHECK(o.embedded.edge_margin == 0.01);
  o.embedded.edge_margin = 0.03;
  const auto r = make_front_end(o, enc)->process(photo, "cut.png");
  const double margin = 0.03 * std::max(photo.cols, photo.rows);
  int kept = 0;
  for (int j = 0; j < 17; ++j) {
    const float x = r.keypoints[3 * j], y = r.keypoints[3 * j + 1], s = r.keypoints[3 * j + 2];
    const double edge = std::min({double(x), double(y), photo.cols - double(x), photo.rows - double(y)});
    INFO("joint " << j << " at (" << x << ", " << y << ") score " << s);
    if (s < 0.3 || edge < margin) CHECK(r.proxy.visible[size_t(j)] == 0);
    kept += r.proxy.visible[size_t(j)];
  }
  CHECK(kept >= 7);  // face, shoulders, arms
  // Knees and ankles are outside the cut photo: none reaches the proxy.
  for (int j : {13, 14, 15, 16}) CHECK(r.proxy.visible[size_t(j)] == 0);

  // Both rules off: the same detections, more joints drawn.
  o.embedded.edge_margin = 0;
  o.embedded.score_threshold = 0;
  const auto off = make_front_end(o, enc)->process(photo, "cut.png");
  int kept_off = 0;
  for (auto v : off.proxy.visible) kept_off += v;
  CHECK(kept_off > kept);
  for (int k = 0; k < 51; ++k) CHECK(off.keypoints[size_t(k)] == r.keypoints[size_t(k)]);

  o.embedded.edge_margin = 0.5;
  CHECK_THROWS_WITH(o.embedded.check(), Contains("edge_margin"));
}

TEST_CASE("embedded front end: auto segmentation picks BlazePose for a whole body, selfie for a cut one",
          "[proxy]") {
  const std::string dir = test::models_dir();
  if (dir.empty()) return;
  encoding::ProxyEncoding enc;
  enc.resolution = 64;
  FrontEndOptions o;
  o.embedded.models_dir = dir;
  CHECK(o.embedded.segmentation_model == SegmentationModel::kAuto);  // the default
  const cv::Mat tile =
      io::load_image_rgb(std::string(MSHAPE_SOURCE_DIR) + "/tests/fixtures/tfjs/input_2.png");
  auto run = [&](SegmentationModel m, const cv::Mat& photo) {
    FrontEndOptions om = o;
    om.embedded.segmentation_model = m;
    return make_front_end(om, enc)->process(photo, "p.png");
  };
  auto same = [](const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF) == 0; };

  // The whole T-pose body: knees and ankles in the photo -> BlazePose.
  const auto bp = run(SegmentationModel::kBlazePose, tile);
  const auto sf = run(SegmentationModel::kSelfie, tile);
  const auto au = run(SegmentationModel::kAuto, tile);
  CHECK(same(au.probability, bp.probability));
  CHECK_FALSE(same(au.probability, sf.probability));
  // both = the per-pixel maximum before the warp back, so (bilinear weights
  // being non-negative) never below either model's warped probability.
  const auto bo = run(SegmentationModel::kBoth, tile);
  cv::Mat lo;
  cv::max(bp.probability, sf.probability, lo);
  cv::Mat below = bo.probability < lo - 1e-6;
  CHECK(cv::countNonZero(below) == 0);

  // Cut below the hips: the legs are out of the photo -> selfie.
  const int cut = int(std::lround(bp.keypoints[3 * 11 + 1] +
                                  0.35 * (bp.keypoints[3 * 13 + 1] - bp.keypoints[3 * 11 + 1])));
  REQUIRE(cut < tile.rows);
  const cv::Mat photo = tile(cv::Rect(0, 0, tile.cols, cut)).clone();
  CHECK(same(run(SegmentationModel::kAuto, photo).probability,
             run(SegmentationModel::kSelfie, photo).probability));
  // A presence threshold above any score sends the whole body to selfie too.
  o.embedded.presence_threshold = 1.0;
  CHECK(same(run(SegmentationModel::kAuto, tile).probability, sf.probability));

  o.embedded.presence_threshold = 1.5;
  CHECK_THROWS_WITH(o.embedded.check(), Contains("presence_threshold"));
}
