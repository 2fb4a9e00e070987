// The demo end to end on the project's sample renders with a small randomly
// initialised network, plus every kind of bad input: each is skipped with a
// one-line message naming it, the rest goes on, and the exit status is
// non-zero only when no image is usable.
#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "body/body_model.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "common/open_body.h"
#include "common/test_support.h"
#include "core/fs.h"
#include "demo/demo.h"
#include "demo/figures.h"
#include "demo/samples.h"
#include "encoding/proxy.h"
#include "io/image.h"
#include "io/json_file.h"
#include "io/mesh.h"
#include "model/combine.h"
#include "model/head.h"

namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  // Per process: ctest runs the test cases in parallel processes that each
  // build the shared fixtures.
  const auto d =
      fs::temp_directory_path() / ("mshape_test_demo_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

mshape::body::BodyModel& body_model() { return mshape::test::open_body_model(); }

const std::vector<mshape::demo::SampleRender>& samples() {
  static const auto s = mshape::demo::render_sample_group(*body_model());
  return s;
}

// A small random network at 64² (the demo's machinery does not depend on the weights).
mshape::model::DistributionNetwork& network() {
  static mshape::model::DistributionNetwork net = [] {
    torch::manual_seed(3);
    mshape::model::NetworkOptions o;
    o.encoder.width = 8;
    mshape::model::DistributionNetwork n(o);
    n->eval();
    return n;
  }();
  return net;
}

mshape::demo::PredictFn predictor() {
  return [](const at::Tensor& x) { return network()->forward(x); };
}

// Test front end: the render's own mask and keypoints (looked up by file
// stem), a square crop of 1.2 x the mask's bounding box, encoding::make_proxy.
// Images whose size differs from the render get mask and joints resampled.
mshape::demo::ProxyFn mask_front_end(
    std::map<std::string, const mshape::demo::SampleRender*> by_stem) {
  return [by_stem](const cv::Mat& rgb, const std::string& path, mshape::encoding::Proxy* out,
                   std::string* why) {
    const auto it = by_stem.find(fs::path(path).stem().string());
    if (it == by_stem.end()) {
      *why = path + ": no person found";
      return false;
    }
    const auto& s = *it->second;
    const double fx = double(rgb.cols) / s.rgb.cols, fy = double(rgb.rows) / s.rgb.rows;
    cv::Mat mask;
    cv::resize(s.mask, mask, rgb.size(), 0, 0, cv::INTER_NEAREST);
    std::array<float, 51> j = s.joints;
    for (int k = 0; k < 17; ++k) {
      j[3 * k] *= float(fx);
      j[3 * k + 1] *= float(fy);
      j[3 * k + 2] = j[3 * k + 2] > 0 ? 0.9f : 0.f;
    }
    const cv::Rect box = cv::boundingRect(mask);
    mshape::encoding::ProxyEncoding po;
    po.resolution = 64;
    const auto crop =
        mshape::encoding::square_crop(box.x + 0.5 * box.width, box.y + 0.5 * box.height,
                                  1.2 * std::max(box.width, box.height), po.resolution);
    *out = mshape::encoding::make_proxy(mask, j.data(), crop, po);
    return true;
  };
}

std::map<std::string, const mshape::demo::SampleRender*> stems_of(
    const std::vector<mshape::demo::SampleRender>& s, const std::string& suffix = "") {
  std::map<std::string, const mshape::demo::SampleRender*> m;
  for (const auto& r : s) m[r.name + suffix] = &r;
  return m;
}

using mshape::test::exif_orientation_segment;

int count_temp_files(const fs::path& dir) {
  int n = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    n += e.path().filename().string().find(".tmp.") != std::string::npos;
  return n;
}

// The sample group written as photos under dir/photos (returned), and
// options that refine it quickly (few samples, small views, 30 steps).
fs::path sample_photos(const fs::path& dir) {
  const auto in = dir / "photos";
  mshape::demo::write_sample_group(in.string(), samples());
  return in;
}
mshape::demo::DemoOptions quick_refine_options() {
  mshape::demo::DemoOptions opt;
  opt.uncertainty_samples = 20;
  opt.view_size = 128;
  opt.refinement.steps = 30;
  return opt;
}

}  // namespace

TEST_CASE("sample renders show a person with exact masks and keypoints", "[demo]") {
  const auto& s = samples();
  REQUIRE(s.size() == 4);
  for (const auto& r : s) {
    INFO(r.name);
    CHECK(r.rgb.cols == 360);
    CHECK(r.rgb.rows == 480);
    const double fill = cv::countNonZero(r.mask) / double(r.mask.total());
    CHECK(fill > 0.05);
    CHECK(fill < 0.4);
    // Keypoints in frame, and the hips inside the mask.
    for (int k = 0; k < 17; ++k) CHECK(r.joints[3 * k + 2] == 2.f);
    for (int k : {11, 12})
      CHECK(r.mask.at<uint8_t>(int(r.joints[3 * k + 1]), int(r.joints[3 * k])) == 255);
    // The person differs in colour from the background (a detector's cue).
    const cv::Scalar in = cv::mean(r.rgb, r.mask), out = cv::mean(r.rgb, 255 - r.mask);
    CHECK(std::abs(in[0] - out[0]) + std::abs(in[1] - out[1]) + std::abs(in[2] - out[2]) > 40);
  }
  // Deterministic.
  const auto again = mshape::demo::render_sample_group(*body_model());
  CHECK(cv::norm(again[2].rgb, s[2].rgb, cv::NORM_INF) == 0);
}

TEST_CASE("weak-perspective overlay lands on the projected joints", "[demo]") {
  // A camera (s, tx, ty) and crop: a body-frame point p projects to crop
  // normalised s·(diag(1,-1)p_xy + t); the photo view maps it to photo pixels.
  const float cam[3] = {0.8f, 0.1f, -0.2f};
  const auto crop = mshape::encoding::square_crop(300, 200, 250, 64);
  const auto view = mshape::demo::weak_perspective_view(cam, crop, 0.5, 320, 240);
  const float p[3] = {0.3f, 0.5f, 0.1f};
  const auto pc = mshape::demo::camera_from_body(p, 1);
  const double nx = cam[0] * (pc[0] + cam[1]), ny = cam[0] * (pc[1] + cam[2]);
  double u, v;
  crop.invert((nx + 1) * 32, (ny + 1) * 32, &u, &v);
  CHECK(view.k * pc[0] + view.u0 == Approx(0.5 * u));
  CHECK(view.k * pc[1] + view.v0 == Approx(0.5 * v));
}

TEST_CASE("demo end to end on the sample group writes every output", "[demo]") {
  const auto dir = temp_dir("e2e");
  const auto in = dir / "photos";
  const auto paths = mshape::demo::write_sample_group(in.string(), samples());
  REQUIRE(paths.size() == 4);
  // The files front end's sidecars are in subfolders: only the photos are inputs.
  CHECK(fs::exists(in / "masks" / "sample_1_front.png"));
  CHECK(fs::exists(in / "annotations" / "keypoints.json"));
  mshape::demo::DemoOptions opt;
  opt.uncertainty_samples = 20;
  opt.view_size = 256;
  opt.height_cm = 175;
  const auto out = dir / "out";
  const auto res = mshape::demo::run_demo({in.string()}, out.string(), opt, *body_model(),
                                          mask_front_end(stems_of(samples())), predictor(), "test");
  CHECK(res.inputs == 4);
  CHECK(res.usable == 4);
  CHECK(res.skipped.empty());
  CHECK(mshape::demo::exit_code(res) == 0);
  for (const auto& r : samples())
    for (const char* suffix : {"_proxy.png", "_mesh.png", "_uncertainty.png"}) {
      const auto f = out / "images" / (r.name + suffix);
      INFO(f);
      REQUIRE(fs::exists(f));
      CHECK(mshape::io::load_image_rgb(f.string()).cols >= 64);
    }
  const auto posed = mshape::io::load_obj((out / "meshes" / "sample_3_side_posed.obj").string());
  CHECK(posed.num_vertices() == body_model()->num_vertices());
  const auto tpose = mshape::io::load_ply((out / "shape_tpose.ply").string());
  CHECK(tpose.num_faces() == body_model()->faces().size(0));
  for (const char* f : {"shape_tpose.obj", "shape_front.png", "shape_side.png",
                        "shape_uncertainty.png", "index.html", "results.json"})
    CHECK(fs::exists(out / f));
  CHECK(count_temp_files(out) == 0);
  // The JSON holds every parameter; the measurements are scaled to the height.
  const auto j = mshape::io::load_json_file((out / "results.json").string());
  REQUIRE(j.at("images").size() == 4);
  const auto& im = j.at("images").at(0);
  CHECK(im.at("pose_mean").size() == 69);
  CHECK(im.at("pose_var").size() == 69);
  CHECK(im.at("shape_var").size() == 10);
  CHECK(im.at("camera").size() == 3);
  CHECK(im.at("global_rotmat").size() == 9);
  CHECK(j.at("shape").at("mean").size() == 10);
  CHECK(j.at("measurements").at("height_cm").get<double>() == Approx(175));
  CHECK(res.measurements.chest_cm > 40);
  CHECK(res.measurements.chest_cm < 200);
  CHECK(im.at("uncertainty_mean_cm").get<double>() > 0);
  // The fit to the proxy, per image and for the group (demo/fit.h; the exact
  // mask and keypoints of the test front end keep every joint).
  CHECK(im.at("fit").at("joint_count").get<double>() == 17);
  CHECK(im.at("fit").at("joint_distance").get<double>() >= 0);
  CHECK(im.at("fit").at("silhouette_iou").get<double>() >= 0);
  CHECK(im.at("fit").at("silhouette_iou").get<double>() <= 1);
  REQUIRE(res.fit.size() == 4);
  CHECK(j.at("fit").at("joint_count").get<double>() == 68);
  CHECK(j.at("fit").at("silhouette_iou").get<double>() == Approx(res.fit_mean.silhouette_iou));
  // PC of four images has a smaller variance than any one of them.
  for (int k = 0; k < 10; ++k) {
    double mn = 1e30;
    for (size_t i = 0; i < 4; ++i)
      mn = std::min(mn, j.at("images").at(i).at("shape_var").at(k).get<double>());
    CHECK(res.fused_shape_var[k] < mn);
  }
  const auto html = mshape::read_text_file((out / "index.html").string());
  CHECK(html.find("images/sample_4_back_uncertainty.png") != std::string::npos);
  CHECK(html.find("chest") != std::string::npos);
  CHECK(html.find("Fit to the detections") != std::string::npos);
  CHECK(html.find("silhouette IoU") != std::string::npos);
  CHECK(res.timing_summary().find("images/s") != std::string::npos);
  CHECK(res.times.network > 0);
}

TEST_CASE("demo refinement: refined outputs beside the network's, which stay unchanged",
          "[demo][refine]") {
  const auto dir = temp_dir("refine");
  const auto in = sample_photos(dir);
  auto opt = quick_refine_options();
  const auto on = dir / "on", off = dir / "off";
  const auto front = mask_front_end(stems_of(samples()));
  const auto r_on =
      mshape::demo::run_demo({in.string()}, on.string(), opt, *body_model(), front, predictor());
  opt.refine = false;
  const auto r_off =
      mshape::demo::run_demo({in.string()}, off.string(), opt, *body_model(), front, predictor());
  REQUIRE(r_on.usable == 4);
  REQUIRE(r_off.usable == 4);
  // Off: no refined key, file or figure.
  const auto j_off = mshape::io::load_json_file((off / "results.json").string());
  CHECK(!j_off.contains("refined"));
  CHECK(!j_off.at("images").at(0).contains("refined"));
  CHECK(!fs::exists(off / "images" / "sample_1_front_refined_mesh.png"));
  CHECK(r_off.refined_fit.empty());
  // On: the network's pictures, meshes and numbers are those of the run
  // without refinement, byte for byte (its samples use their own generator).
  for (const auto& r : samples())
    for (const std::string& f : {"images/" + r.name + "_mesh.png",
                                "images/" + r.name + "_uncertainty.png",
                                "meshes/" + r.name + "_posed.obj", "meshes/" + r.name + "_posed.ply"}) {
      INFO(f);
      CHECK(mshape::read_text_file((on / f).string()) == mshape::read_text_file((off / f).string()));
    }
  for (const char* f : {"shape_tpose.obj", "shape_front.png", "shape_uncertainty.png"})
    CHECK(mshape::read_text_file((on / f).string()) == mshape::read_text_file((off / f).string()));
  const auto j_on = mshape::io::load_json_file((on / "results.json").string());
  for (size_t i = 0; i < 4; ++i) {
    const auto& a = j_on.at("images").at(i);
    const auto& b = j_off.at("images").at(i);
    for (const char* k : {"pose_mean", "pose_var", "shape_mean", "shape_var", "global_orient",
                          "camera", "fit", "uncertainty_mean_cm"})
      CHECK(mshape::io::dump_json(a.at(k)) == mshape::io::dump_json(b.at(k)));
    // The refined block has the network's keys and shapes.
    const auto& rj = a.at("refined");
    CHECK(rj.at("pose_mean").size() == 69);
    CHECK(rj.at("pose_var").size() == 69);
    CHECK(rj.at("shape_mean").size() == 10);
    CHECK(rj.at("shape_var").size() == 10);
    CHECK(rj.at("global_orient").size() == 3);
    CHECK(rj.at("global_rotmat").size() == 9);
    CHECK(rj.at("camera").size() == 3);
    CHECK(mshape::io::dump_json(rj.at("fit_before")) == mshape::io::dump_json(a.at("fit")));
    CHECK(rj.at("status").get<std::string>() == "refined");
    CHECK(fs::exists(on / rj.at("files").at("mesh").get<std::string>()));
    CHECK(fs::exists(on / rj.at("files").at("obj").get<std::string>()));
  }
  // The fused images share one refined β.
  CHECK(mshape::io::dump_json(j_on.at("images").at(0).at("refined").at("shape_mean")) ==
        mshape::io::dump_json(j_on.at("images").at(3).at("refined").at("shape_mean")));
  CHECK(j_on.at("refined").at("shape").at("mean").size() == 10);
  for (const char* f : {"shape_tpose_refined.obj", "shape_tpose_refined.ply",
                        "shape_refined_front.png", "shape_refined_side.png"})
    CHECK(fs::exists(on / f));
  // Refinement fits the exact masks and keypoints of the test front end better.
  REQUIRE(r_on.refined_fit.size() == 4);
  CHECK(r_on.refined_fit_mean.joint_distance < r_on.fit_mean.joint_distance);
  CHECK(r_on.refined_fit_mean.silhouette_iou > r_on.fit_mean.silhouette_iou);
  CHECK(r_on.times.refine > 0);
  CHECK(r_on.timing_summary().find("refinement") != std::string::npos);
  const auto html = mshape::read_text_file((on / "index.html").string());
  CHECK(html.find("images/sample_2_walk_refined_mesh.png") != std::string::npos);
  CHECK(html.find("After refinement") != std::string::npos);
  CHECK(count_temp_files(on) == 0);
}

TEST_CASE("demo refinement through the photos' focal length: fitted, measured and drawn through "
          "that pinhole",
          "[demo][refine]") {
  const auto dir = temp_dir("refine_pinhole");
  const auto in = sample_photos(dir);
  auto opt = quick_refine_options();
  const auto front = mask_front_end(stems_of(samples()));
  const auto weak = dir / "weak", pin = dir / "pinhole";
  const auto r_weak =
      mshape::demo::run_demo({in.string()}, weak.string(), opt, *body_model(), front, predictor());
  // The samples' own camera: f = 1.4 × 480 px on a 480 px longer side (demo/samples.cpp).
  opt.focal_35mm = 1.4 * 36;
  const auto r_pin =
      mshape::demo::run_demo({in.string()}, pin.string(), opt, *body_model(), front, predictor());
  REQUIRE(r_pin.usable == 4);
  const auto jw = mshape::io::load_json_file((weak / "results.json").string());
  const auto jp = mshape::io::load_json_file((pin / "results.json").string());
  for (size_t i = 0; i < 4; ++i) {
    const auto& a = jp.at("images").at(i);
    INFO(a.at("path").get<std::string>());
    // The network's answer does not depend on the camera the refinement assumes.
    CHECK(mshape::io::dump_json(a.at("fit")) == mshape::io::dump_json(jw.at("images").at(i).at("fit")));
    CHECK(!jw.at("images").at(i).at("refined").contains("pinhole"));
    const auto& ph = a.at("refined").at("pinhole");
    // f = 2·f_px·scale/R in the crop's normalised frame: the crop is about
    // the person's box × 1.2, so a bit over 2 × 672 / (1.2 × ~420 px).
    CHECK(ph.at("focal_crop").get<double>() > 1.0);
    CHECK(ph.at("focal_crop").get<double>() < 10.0);
    CHECK(ph.at("principal_crop").size() == 2);
  }
  // Drawn through the pinhole: another refined overlay, the same network one.
  CHECK(mshape::read_text_file((pin / "images/sample_1_front_refined_mesh.png").string()) !=
        mshape::read_text_file((weak / "images/sample_1_front_refined_mesh.png").string()));
  CHECK(mshape::read_text_file((pin / "images/sample_1_front_mesh.png").string()) ==
        mshape::read_text_file((weak / "images/sample_1_front_mesh.png").string()));
  // The renders are pinhole images: their own camera fits them at least as well.
  CHECK(r_pin.refined_fit_mean.joint_distance <= r_weak.refined_fit_mean.joint_distance + 2e-3);
  opt.focal_35mm = -1;
  CHECK_THROWS_WITH(opt.check(), Catch::Contains("focal_35mm must be >= 0"));
}

TEST_CASE("demo focal_from_exif: each JPEG's own EXIF focal length, weak perspective without one",
          "[demo][refine]") {
  const auto dir = temp_dir("refine_exif");
  const auto photos = sample_photos(dir);
  // The samples (JPEGs) copied byte for byte, the first three with an EXIF
  // block inserted after SOI: FocalLengthIn35mmFilm 50 (big-endian TIFF) and
  // a FocalLength; the last without.
  const auto in = dir / "jpeg";
  fs::create_directories(in);
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(photos))
    if (e.path().extension() == ".jpg") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  REQUIRE(names.size() == 4);
  for (size_t i = 0; i < names.size(); ++i) {
    auto jpg = mshape::read_file((photos / names[i]).string());
    REQUIRE(jpg.size() > 2);
    if (i < 3) {
      const auto seg = mshape::test::exif_focal_segment(50, 61, 10, /*big_endian=*/true);
      jpg.insert(jpg.begin() + 2, seg.begin(), seg.end());
    }
    std::ofstream((in / names[i]).string(), std::ios::binary)
        .write(reinterpret_cast<const char*>(jpg.data()), std::streamsize(jpg.size()));
  }
  auto opt = quick_refine_options();
  opt.focal_from_exif = true;
  const auto out = dir / "out";
  const auto r = mshape::demo::run_demo({in.string()}, out.string(), opt, *body_model(),
                                        mask_front_end(stems_of(samples())), predictor());
  REQUIRE(r.usable == 4);
  const auto j = mshape::io::load_json_file((out / "results.json").string());
  for (size_t i = 0; i < 4; ++i) {
    const auto& a = j.at("images").at(i);
    INFO(a.at("path").get<std::string>());
    if (i < 3) {
      CHECK(a.at("focal_source") == "exif");
      CHECK(a.at("focal_35mm").get<double>() == 50.0);
      CHECK(a.at("exif").at("focal_mm").get<double>() == Approx(6.1));
      // f = 50/36 × the longer side in photo pixels, into the crop's normalised frame.
      const auto& c = a.at("crop");
      const double f_px = 50.0 / 36.0 * std::max(a.at("width").get<int>(), a.at("height").get<int>());
      CHECK(a.at("refined").at("pinhole").at("focal_crop").get<double>() ==
            Approx(2.0 * f_px * c.at("scale").get<double>() / c.at("resolution").get<int>())
                .epsilon(1e-6));
    } else {
      CHECK(a.at("focal_source") == "none");
      CHECK(a.at("focal_35mm").is_null());
      CHECK(!a.contains("exif"));
      CHECK(!a.at("refined").contains("pinhole"));
    }
  }
}

TEST_CASE("bad inputs are skipped one line each and the rest is processed", "[demo]") {
  const auto dir = temp_dir("bad");
  const auto in = dir / "photos";
  fs::create_directories(in);
  const auto& s = samples();
  auto bgr = [](const cv::Mat& rgb) {
    cv::Mat b;
    cv::cvtColor(rgb, b, cv::COLOR_RGB2BGR);
    return b;
  };
  // Usable variants of the renders: grayscale, alpha, 16-bit, another size.
  cv::Mat gray, rgba, deep, big;
  cv::cvtColor(s[0].rgb, gray, cv::COLOR_RGB2GRAY);
  cv::imwrite((in / "gray.png").string(), gray);
  cv::cvtColor(bgr(s[1].rgb), rgba, cv::COLOR_BGR2BGRA);
  cv::imwrite((in / "alpha.png").string(), rgba);
  bgr(s[2].rgb).convertTo(deep, CV_16UC3, 257);
  cv::imwrite((in / "deep16.png").string(), deep);
  cv::resize(bgr(s[3].rgb), big, cv::Size(540, 720));
  cv::imwrite((in / "bigger.jpg").string(), big);
  // A phone-style JPEG stored sideways with EXIF orientation 6 (rotate 90° clockwise).
  {
    cv::Mat sideways;
    cv::rotate(bgr(s[0].rgb), sideways, cv::ROTATE_90_COUNTERCLOCKWISE);
    std::vector<uchar> jpg;
    cv::imencode(".jpg", sideways, jpg, {cv::IMWRITE_JPEG_QUALITY, 95});
    const auto seg = exif_orientation_segment(6);
    jpg.insert(jpg.begin() + 2, seg.begin(), seg.end());
    std::ofstream((in / "exif.jpg").string(), std::ios::binary)
        .write(reinterpret_cast<const char*>(jpg.data()), std::streamsize(jpg.size()));
  }
  // Unusable: corrupt JPEG, text, empty file, tiny image, no person.
  std::vector<uchar> jpg;
  cv::imencode(".jpg", bgr(s[0].rgb), jpg);
  std::ofstream((in / "corrupt.jpg").string(), std::ios::binary)
      .write(reinterpret_cast<const char*>(jpg.data()), 40);
  std::ofstream((in / "notes.txt").string()) << "not an image\n";
  std::ofstream((in / "empty.png").string());
  cv::imwrite((in / "tiny.png").string(), cv::Mat(12, 20, CV_8UC3, cv::Scalar(1, 2, 3)));
  cv::imwrite((in / "nobody.png").string(), cv::Mat(100, 100, CV_8UC3, cv::Scalar(9, 9, 9)));

  std::map<std::string, const mshape::demo::SampleRender*> stems = {
      {"gray", &s[0]}, {"alpha", &s[1]}, {"deep16", &s[2]}, {"bigger", &s[3]}, {"exif", &s[0]}};
  mshape::demo::DemoOptions opt;
  opt.uncertainty_samples = 8;
  opt.view_size = 128;
  const auto out = dir / "out";
  const auto res =
      mshape::demo::run_demo({in.string(), (dir / "missing.jpg").string()}, out.string(), opt,
                             *body_model(), mask_front_end(stems), predictor());
  CHECK(res.usable == 5);
  CHECK(mshape::demo::exit_code(res) == 0);
  std::map<std::string, std::string> why;
  for (const auto& [p, w] : res.skipped) why[fs::path(p).filename().string()] = w;
  REQUIRE(why.size() == 6);
  for (const auto& [name, w] : why) {
    INFO(name << ": " << w);
    CHECK(w.find(name) != std::string::npos);  // names the image
    CHECK(w.find('\n') == std::string::npos);  // one line
  }
  CHECK_THAT(why["tiny.png"], Catch::Contains("too small"));
  CHECK_THAT(why["empty.png"], Catch::Contains("empty"));
  CHECK_THAT(why["nobody.png"], Catch::Contains("no person"));
  CHECK_THAT(why["missing.jpg"], Catch::Contains("no such file"));
  CHECK(why.count("corrupt.jpg"));
  CHECK(why.count("notes.txt"));
  // The decoded variants are full-size RGB, so their pictures exist.
  for (const char* stem : {"gray", "alpha", "deep16", "bigger", "exif"})
    CHECK(fs::exists(out / "images" / (std::string(stem) + "_mesh.png")));
  // The EXIF image was used upright: photo | render, each 360 x 480.
  const auto exif_pic = mshape::io::load_image_rgb((out / "images" / "exif_mesh.png").string());
  CHECK(exif_pic.rows == 480);
  CHECK(exif_pic.cols == 2 * 360 + 6);
  const auto j = mshape::io::load_json_file((out / "results.json").string());
  CHECK(j.at("skipped").size() == 6);

  // Nothing usable: non-zero exit, no group outputs; an empty folder too.
  const auto none = mshape::demo::run_demo(
      {(in / "notes.txt").string(), (in / "tiny.png").string()}, (dir / "out2").string(), opt,
      *body_model(), mask_front_end(stems), predictor());
  CHECK(none.usable == 0);
  CHECK(mshape::demo::exit_code(none) == 1);
  CHECK_FALSE(fs::exists(dir / "out2" / "results.json"));
  fs::create_directories(dir / "empty_folder");
  const auto empty =
      mshape::demo::run_demo({(dir / "empty_folder").string()}, (dir / "out3").string(), opt,
                             *body_model(), mask_front_end(stems), predictor());
  CHECK(mshape::demo::exit_code(empty) == 1);
  REQUIRE(empty.skipped.size() == 1);
  CHECK_THAT(empty.skipped[0].second, Catch::Contains("folder has no files"));
}

TEST_CASE("colour bar and nice ceilings", "[demo]") {
  CHECK(mshape::demo::nice_ceiling(3.2) == Approx(5));
  CHECK(mshape::demo::nice_ceiling(0.7) == Approx(1));
  CHECK(mshape::demo::nice_ceiling(1.0) == Approx(1));
  CHECK(mshape::demo::nice_ceiling(11) == Approx(20));
  CHECK(mshape::demo::nice_ceiling(24) == Approx(25));
  const cv::Mat img(200, 100, CV_8UC3, cv::Scalar(0, 0, 0));
  const auto bar = mshape::demo::with_colour_bar(img, 5, "cm");
  CHECK(bar.rows == 200);
  CHECK(bar.cols > 100);
  // Top of the bar is the map's high end (yellow-ish), bottom its low end.
  const auto top = bar.at<cv::Vec3b>(20, 100 + 12 + 9),
             bottom = bar.at<cv::Vec3b>(160, 100 + 12 + 9);
  CHECK(int(top[0]) + top[1] > int(bottom[0]) + bottom[1]);
}

TEST_CASE("an image whose shape disagrees with the group is flagged and left out", "[demo]") {
  // Hand-made Gaussians (the network's weights do not matter here): the four
  // samples predict β ~ N(0.1·i, 0.05), the odd image N(3, 0.05). The odd
  // image is marked in its proxy (silhouette pixel 0 = 0.5) by the front end.
  const auto dir = temp_dir("outlier");
  const auto in = dir / "photos";
  mshape::demo::write_sample_group(in.string(), samples());
  fs::copy_file(in / "sample_1_front.jpg", in / "zz_odd.jpg");
  auto stems = stems_of(samples());
  stems["zz_odd"] = &samples()[0];
  const auto base = mask_front_end(stems);
  const mshape::demo::ProxyFn front = [base](const cv::Mat& rgb, const std::string& path,
                                             mshape::encoding::Proxy* out, std::string* why) {
    if (!base(rgb, path, out, why)) return false;
    if (fs::path(path).stem() == "zz_odd") out->data[0] = 0.5f;
    return true;
  };
  const mshape::demo::PredictFn predict = [](const at::Tensor& x) {
    auto p = network()->forward(x);
    const int64_t b = x.size(0);
    const auto odd = (x.select(1, 0).select(1, 0).select(1, 0) == 0.5f).to(torch::kFloat32);
    const auto idx = torch::arange(b, torch::kFloat32);
    p.shape_mean = (0.1f * idx * (1 - odd) + 3.0f * odd).view({b, 1}).expand({b, 10}).contiguous();
    p.shape_log_var = torch::full({b, 10}, std::log(0.05f));
    return p;
  };
  mshape::demo::DemoOptions opt;
  opt.uncertainty_samples = 10;
  opt.view_size = 128;
  const auto res = mshape::demo::run_demo({in.string()}, (dir / "out").string(), opt, *body_model(),
                                          front, predict);
  REQUIRE(res.usable == 5);
  REQUIRE(res.outliers.size() == 1);
  CHECK(fs::path(res.outliers[0]).filename() == "zz_odd.jpg");
  CHECK(res.fused == 4);
  CHECK_FALSE(res.inconsistent);
  // The fused shape is the product of the four samples alone: mean 0.15.
  CHECK(res.fused_shape_mean[0] == Approx(0.15).margin(1e-5));
  CHECK(res.fused_shape_var[0] == Approx(0.05 / 4).epsilon(1e-4));
  const auto j = mshape::io::load_json_file((dir / "out" / "results.json").string());
  CHECK(j.at("outlier_test").at("threshold").get<double>() == Approx(opt.outlier_threshold));
  CHECK(j.at("outlier_test").at("dof").get<double>() == 10);
  CHECK(j.at("outlier_test").at("outliers").size() == 1);
  CHECK(j.at("shape").at("fused_images").get<double>() == 4);
  for (size_t i = 0; i < 5; ++i) {
    const auto& im = j.at("images").at(i);
    const bool odd = fs::path(im.at("path").get<std::string>()).stem() == "zz_odd";
    INFO(im.at("path").get<std::string>());
    CHECK(im.at("outlier").get<bool>() == odd);
    CHECK(im.at("fused").get<bool>() == !odd);
    CHECK((im.at("outlier_chi2").get<double>() > opt.outlier_threshold) == odd);
  }
  const auto html = mshape::read_text_file((dir / "out" / "index.html").string());
  CHECK(html.find("<b>outlier</b>, left out of the fused shape") != std::string::npos);
  CHECK(html.find("4 of 5 image(s)") != std::string::npos);

  // demo.keep_outliers: still reported, but fused: mean (0+0.1+0.2+0.3+3)/5.
  opt.keep_outliers = true;
  const auto kept = mshape::demo::run_demo({in.string()}, (dir / "out_keep").string(), opt,
                                           *body_model(), front, predict);
  CHECK(kept.outliers.size() == 1);
  CHECK(kept.fused == 5);
  CHECK(kept.fused_shape_mean[0] == Approx(0.72).margin(1e-5));

  // A pair cannot say which image is odd: both used, the group reported inconsistent.
  opt.keep_outliers = false;
  const auto pair =
      mshape::demo::run_demo({(in / "sample_2_walk.jpg").string(), (in / "zz_odd.jpg").string()},
                             (dir / "out_pair").string(), opt, *body_model(), front, predict);
  CHECK(pair.outliers.empty());
  CHECK(pair.fused == 2);
  CHECK(pair.inconsistent);
  // One image: no test (null in results.json).
  const auto one =
      mshape::demo::run_demo({(in / "zz_odd.jpg").string()}, (dir / "out_one").string(), opt,
                             *body_model(), front, predict);
  CHECK(one.fused == 1);
  const auto j1 = mshape::io::load_json_file((dir / "out_one" / "results.json").string());
  CHECK(j1.at("images").at(0).at("outlier_chi2").is_null());
  CHECK_FALSE(j1.at("images").at(0).at("outlier").get<bool>());

  // The threshold is checked.
  opt.outlier_threshold = 0;
  CHECK_THROWS_WITH(opt.check(), Catch::Contains("outlier_threshold must be"));
}

TEST_CASE("demo combine: pc, mean and pc_prior fuse the images' Gaussians as model/combine.h does",
          "[demo][combine]") {
  const auto dir = temp_dir("combine");
  const auto in = dir / "photos";
  mshape::demo::write_sample_group(in.string(), samples());
  const auto front = mask_front_end(stems_of(samples()));
  // Known β Gaussians per image (in input order): means 0.5, 0.6, 0.7, 0.8 in
  // every component, variance 0.05.
  const mshape::demo::PredictFn predict = [](const at::Tensor& x) {
    auto p = network()->forward(x);
    const int64_t b = x.size(0);
    p.shape_mean =
        (0.5f + 0.1f * torch::arange(b, torch::kFloat32)).view({b, 1}).expand({b, 10}).contiguous();
    p.shape_log_var = torch::full({b, 10}, std::log(0.05f));
    return p;
  };
  const auto means = (0.5 + 0.1 * torch::arange(4, torch::kFloat64)).view({4, 1}).expand({4, 10});
  const auto vars = torch::full({4, 10}, 0.05, torch::kFloat64);
  mshape::demo::DemoOptions opt;
  opt.uncertainty_samples = 10;
  opt.view_size = 128;
  opt.refine = false;
  using mshape::demo::Combine;
  for (const Combine c : {Combine::kPc, Combine::kMean, Combine::kPcPrior}) {
    INFO(mshape::enum_name(c));
    opt.combine = c;
    const auto out = dir / mshape::enum_name(c);
    const auto res = mshape::demo::run_demo({in.string()}, out.string(), opt, *body_model(), front,
                                            predict, "test", /*shape_prior_var=*/2.25);
    REQUIRE(res.fused == 4);
    const auto want = c == Combine::kPc     ? mshape::model::combine_product_of_gaussians(means, vars)
                      : c == Combine::kMean ? mshape::model::combine_mean(means, vars)
                                            : mshape::model::combine_product_with_prior(means, vars,
                                                                                        2.25);
    // The one dispatch both the demo and eval use.
    const auto via = mshape::model::combine_shapes(c, means, vars, 2.25);
    CHECK(torch::allclose(via.mean, want.mean, 0, 1e-15));
    CHECK(torch::allclose(via.var, want.var, 0, 1e-15));
    for (int k = 0; k < 10; ++k) {
      CHECK(res.fused_shape_mean[size_t(k)] == Approx(want.mean[k].item<double>()).epsilon(1e-5));
      CHECK(res.fused_shape_var[size_t(k)] == Approx(want.var[k].item<double>()).epsilon(1e-5));
    }
    const auto j = mshape::io::load_json_file((out / "results.json").string());
    CHECK(j.at("shape").at("combination").get<std::string>() == mshape::enum_name(c));
    // index.html names the fusion in words.
    std::ifstream html(out / "index.html");
    const std::string page((std::istreambuf_iterator<char>(html)), std::istreambuf_iterator<char>());
    CHECK_THAT(page, Catch::Contains(std::string("Fused shape (") + mshape::model::describe(c) + ","));
  }
  // Dividing the prior out un-shrinks the mean: 0.65 · 80 / (80 − 3/2.25).
  CHECK(mshape::model::combine_product_with_prior(means, vars, 2.25).mean[0].item<double>() ==
        Approx(0.65 * 80 / (80 - 3 / 2.25)).epsilon(1e-12));
  // Without the network's prior pc_prior is refused, in one line.
  opt.combine = Combine::kPcPrior;
  CHECK_THROWS_WITH(mshape::demo::run_demo({in.string()}, (dir / "none").string(), opt,
                                           *body_model(), front, predict),
                    Catch::Contains("combine=pc_prior needs the network's training prior"));
  CHECK_FALSE(fs::exists(dir / "none" / "results.json"));
}
