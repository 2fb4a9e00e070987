// The demo as the app runs it: a model file (a small randomly initialised
// network saved with save_model_file), the files front end on a written
// sample group, and — when the detector models are present — the embedded
// front end on the committed data/samples. Also: data/samples is what
// make_samples renders.
#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <opencv2/imgproc.hpp>

#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "common/detector_models.h"
#include "common/process_temp_dir.h"
#include "demo/samples.h"
#include "demo/session.h"
#include "io/config.h"
#include "io/image.h"
#include "io/json_file.h"
#include "pipeline/model_file.h"

namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  return mshape::test::process_temp_dir("mshape_test_session", name);
}

struct Fixture {
  std::string body_path, model_path;
  Fixture() {
    const auto dir = temp_dir("fixture");
    body_path = (dir / "open.npz").string();
    mshape::body::save_open_body_model(body_path, mshape::body::build_open_body_model());
    torch::manual_seed(5);
    mshape::model::NetworkOptions net_opt;
    net_opt.encoder.width = 8;
    mshape::model::DistributionNetwork net(net_opt);
    mshape::pipeline::ModelInfo info;
    info.encoding.resolution = 64;
    info.body_model = body_path;
    model_path = (dir / "random.pt").string();
    mshape::pipeline::save_model_file(model_path, net, net_opt, info);
  }
};
const Fixture& fixture() {
  static const Fixture f;
  return f;
}

mshape::demo::DemoConfig config(const std::vector<std::string>& sets) {
  mshape::demo::DemoConfig cfg;
  std::vector<std::string> all = {"checkpoint=" + fixture().model_path, "runtime.threads=1",
                                  "demo.uncertainty_samples=10", "demo.view_size=128"};
  all.insert(all.end(), sets.begin(), sets.end());
  mshape::io::load_config(cfg, "", all);
  return cfg;
}

}  // namespace

TEST_CASE("demo session: model file + files front end on a sample group", "[demo]") {
  const auto dir = temp_dir("files");
  mshape::body::BodyModel body(mshape::body::load_body_model(fixture().body_path, 10),
                               mshape::body::BodyModelOptions());
  mshape::demo::write_sample_group((dir / "group").string(),
                                   mshape::demo::render_sample_group(*body));
  auto cfg =
      config({"front_end.type=files",
              "front_end.files.keypoints=" + (dir / "group/annotations/keypoints.json").string(),
              "front_end.files.masks=" + (dir / "group/masks").string(), "demo.height_cm=170"});
  mshape::demo::DemoSession session(cfg);
  CHECK(session.describe().find("random.pt") != std::string::npos);
  // The proxies follow the model file (64²); the encoding is not a front-end key.
  CHECK_THROWS_WITH(config({"front_end.proxy.resolution=256"}),
                    Catch::Contains("front_end.proxy.resolution"));
  const auto res = session.run({(dir / "group").string()}, (dir / "out").string());
  CHECK(res.usable == 4);
  CHECK(res.skipped.empty());
  CHECK(res.measurements.height_cm == Approx(170));
  const auto j = mshape::io::load_json_file((dir / "out" / "results.json").string());
  CHECK(j.at("images").at(0).at("crop").at("resolution").get<int64_t>() == 64);
  CHECK(j.at("header").get<std::string>().find("files") != std::string::npos);
}

TEST_CASE("demo session: a truncated JPEG in the group is skipped with a warning, 3 of 4 used",
          "[demo]") {
  const auto dir = temp_dir("truncated");
  mshape::body::BodyModel body(mshape::body::load_body_model(fixture().body_path, 10),
                               mshape::body::BodyModelOptions());
  mshape::demo::write_sample_group((dir / "group").string(),
                                   mshape::demo::render_sample_group(*body));
  // sample_4_back.jpg becomes a 3 kB prefix of sample_2_walk.jpg (OpenCV alone
  // decodes that as a grey smear).
  {
    std::ifstream in((dir / "group/sample_2_walk.jpg").string(), std::ios::binary);
    std::vector<char> bytes(3000);
    in.read(bytes.data(), std::streamsize(bytes.size()));
    std::ofstream out((dir / "group/sample_4_back.jpg").string(), std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
  }
  auto cfg =
      config({"front_end.type=files",
              "front_end.files.keypoints=" + (dir / "group/annotations/keypoints.json").string(),
              "front_end.files.masks=" + (dir / "group/masks").string()});
  mshape::demo::DemoSession session(cfg);
  const auto res = session.run({(dir / "group").string()}, (dir / "out").string());
  CHECK(res.usable == 3);
  REQUIRE(res.skipped.size() == 1);
  CHECK(res.skipped[0].second.find("sample_4_back.jpg: corrupt or truncated JPEG") !=
        std::string::npos);
  const auto j = mshape::io::load_json_file((dir / "out" / "results.json").string());
  CHECK(j.at("images").size() == 3);
}

TEST_CASE("demo session: a missing checkpoint is a one-line error naming it", "[demo]") {
  const std::string kp =
      (fs::path(MSHAPE_SOURCE_DIR) / "data/samples/annotations/keypoints.json").string();
  auto cfg = config(
      {"checkpoint=/nonexistent/model.pt", "front_end.type=files",
       "front_end.files.keypoints=" + kp,
       "front_end.files.masks=" + (fs::path(MSHAPE_SOURCE_DIR) / "data/samples/masks").string()});
  try {
    mshape::demo::DemoSession s(cfg);
    FAIL("no error");
  } catch (const std::exception& e) {
    const std::string msg = e.what();
    CHECK(msg.find("/nonexistent/model.pt") != std::string::npos);
    CHECK(msg.find('\n') == std::string::npos);
  }
}

TEST_CASE("data/samples is what make_samples renders", "[demo]") {
  const fs::path dir = fs::path(MSHAPE_SOURCE_DIR) / "data" / "samples";
  REQUIRE(fs::exists(dir / "annotations" / "keypoints.json"));
  mshape::body::BodyModel body(mshape::body::load_body_model(fixture().body_path, 10),
                               mshape::body::BodyModelOptions());
  const auto renders = mshape::demo::render_sample_group(*body);
  const auto kp = mshape::io::load_json_file((dir / "annotations" / "keypoints.json").string());
  REQUIRE(kp.at("annotations").size() == renders.size());
  uintmax_t bytes = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) bytes += e.file_size();
  CHECK(bytes < 300 * 1024);
  for (size_t i = 0; i < renders.size(); ++i) {
    const auto& r = renders[i];
    INFO(r.name);
    const auto photo = mshape::io::load_image_rgb((dir / (r.name + ".jpg")).string());
    REQUIRE(photo.size() == r.rgb.size());
    cv::Mat diff;
    cv::absdiff(photo, r.rgb, diff);
    CHECK(cv::mean(diff)[0] < 3.0);  // JPEG at quality 90
    const auto mask = mshape::io::load_image_rgb((dir / "masks" / (r.name + ".png")).string());
    cv::Mat m0;
    cv::extractChannel(mask, m0, 0);
    CHECK(cv::countNonZero(m0 != r.mask) < 0.001 * m0.total());
    const auto& a = kp.at("annotations").at(i).at("keypoints");
    for (int k = 0; k < 51; ++k) CHECK(a.at(k).get<double>() == Approx(r.joints[k]).margin(0.02));
  }
}

TEST_CASE("demo session: embedded detectors find the person in data/samples", "[demo]") {
  const std::string models_str = mshape::test::models_dir();
  if (models_str.empty()) return;
  const fs::path models = models_str;
  const auto dir = temp_dir("embedded");
  auto cfg = config({"front_end.type=embedded", "front_end.embedded.models_dir=" + models.string(),
                     "runtime.threads=2"});
  mshape::demo::DemoSession session(cfg);
  const auto res = session.run({(fs::path(MSHAPE_SOURCE_DIR) / "data" / "samples").string()},
                               (dir / "out").string());
  for (const auto& s : res.skipped) UNSCOPED_INFO(s.second);
  CHECK(res.usable == 4);
  // The detected joints agree with the renders' own (within 6 % of the image height).
  const auto j = mshape::io::load_json_file((dir / "out" / "results.json").string());
  const auto kp = mshape::io::load_json_file(
      (fs::path(MSHAPE_SOURCE_DIR) / "data/samples/annotations/keypoints.json").string());
  for (size_t i = 0; i < j.at("images").size(); ++i) {
    const auto& im = j.at("images").at(i);
    const auto& crop = im.at("crop");
    const double s = crop.at("scale").get<double>(), ox = crop.at("offset_x").get<double>(),
                 oy = crop.at("offset_y").get<double>();
    const auto& gt = kp.at("annotations").at(i).at("keypoints");
    int close = 0, confident = 0;
    for (int k = 5; k < 17; ++k) {  // body joints (the face is small at this size)
      if (im.at("joint_visible").at(k).get<double>() < 0.5) continue;
      ++confident;
      const double u = (im.at("joints2d_crop").at(2 * k).get<double>() - ox) / s;
      const double v = (im.at("joints2d_crop").at(2 * k + 1).get<double>() - oy) / s;
      // The sample figure has no face, so front and back look alike and a
      // detector may label the whole body left/right swapped: a joint counts
      // as found when it lies on its own position or on its mirror partner's.
      const int partner = k % 2 ? k + 1 : k - 1;
      for (int g : {k, partner}) {
        const double du = u - gt.at(3 * g).get<double>(), dv = v - gt.at(3 * g + 1).get<double>();
        if (std::sqrt(du * du + dv * dv) < 0.06 * 480) {
          ++close;
          break;
        }
      }
    }
    INFO(im.at("path").get<std::string>() << ": " << close << " of " << confident);
    CHECK(confident >= 8);
    CHECK(close >= confident * 3 / 4);
  }
}
