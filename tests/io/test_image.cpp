// Image loading (gray, alpha, 16-bit, EXIF orientation, bad files) and PNG saving.

#include "core/torch_api.h"

#include <catch2/catch.hpp>
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "common/test_support.h"
#include "core/error.h"
#include "io/image.h"

namespace io = mshape::io;

namespace {

std::string tmp_path(const std::string& leaf) {
  auto dir = std::filesystem::temp_directory_path() / "mshape_tests_io_image";
  std::filesystem::create_directories(dir);
  return (dir / leaf).string();
}

void write_bytes(const std::string& path, const std::vector<uchar>& b) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

std::vector<uchar> encode(const std::string& ext, const cv::Mat& bgr) {
  std::vector<uchar> out;
  REQUIRE(cv::imencode(ext, bgr, out));
  return out;
}

std::string error_of(const std::function<void()>& f) {
  return mshape::test::error_of<mshape::Error>(f);
}

using mshape::test::exif_orientation_segment;

}  // namespace

TEST_CASE("load_image_rgb: 8-bit colour PNG keeps RGB order", "[io][image]") {
  cv::Mat bgr(2, 3, CV_8UC3, cv::Scalar(10, 20, 30));  // B=10 G=20 R=30
  bgr.at<cv::Vec3b>(1, 2) = cv::Vec3b(1, 2, 3);
  std::string p = tmp_path("c.png");
  write_bytes(p, encode(".png", bgr));
  cv::Mat rgb = io::load_image_rgb(p);
  REQUIRE(rgb.type() == CV_8UC3);
  CHECK(rgb.rows == 2);
  CHECK(rgb.cols == 3);
  CHECK(rgb.at<cv::Vec3b>(0, 0) == cv::Vec3b(30, 20, 10));
  CHECK(rgb.at<cv::Vec3b>(1, 2) == cv::Vec3b(3, 2, 1));
  torch::Tensor t = io::image_to_tensor(rgb);
  CHECK(t.sizes() == torch::IntArrayRef({2, 3, 3}));
  CHECK(t[1][2][0].item<int>() == 3);
}

TEST_CASE("load_image_rgb: gray, alpha and 16-bit become 8-bit RGB", "[io][image]") {
  cv::Mat gray(3, 2, CV_8UC1, cv::Scalar(77));
  std::string p = tmp_path("g.png");
  write_bytes(p, encode(".png", gray));
  cv::Mat a = io::load_image_rgb(p);
  CHECK(a.type() == CV_8UC3);
  CHECK(a.at<cv::Vec3b>(2, 1) == cv::Vec3b(77, 77, 77));

  cv::Mat bgra(2, 2, CV_8UC4, cv::Scalar(5, 6, 7, 0));  // fully transparent
  write_bytes(p, encode(".png", bgra));
  cv::Mat b = io::load_image_rgb(p);
  CHECK(b.type() == CV_8UC3);
  CHECK(b.at<cv::Vec3b>(0, 0) == cv::Vec3b(7, 6, 5));

  cv::Mat g16(2, 2, CV_16UC1, cv::Scalar(65535));
  g16.at<uint16_t>(1, 1) = 32896;  // 128 * 257 -> 128
  write_bytes(p, encode(".png", g16));
  cv::Mat c = io::load_image_rgb(p);
  CHECK(c.type() == CV_8UC3);
  CHECK(c.at<cv::Vec3b>(0, 0) == cv::Vec3b(255, 255, 255));
  CHECK(c.at<cv::Vec3b>(1, 1) == cv::Vec3b(128, 128, 128));

  cv::Mat c16(1, 1, CV_16UC3, cv::Scalar(257 * 10, 257 * 20, 257 * 30));
  write_bytes(p, encode(".png", c16));
  CHECK(io::load_image_rgb(p).at<cv::Vec3b>(0, 0) == cv::Vec3b(30, 20, 10));
}

TEST_CASE("load_image_rgb applies EXIF orientation", "[io][image]") {
  cv::Mat bgr(8, 16, CV_8UC3, cv::Scalar(0, 0, 0));            // 16 wide, 8 high
  bgr(cv::Rect(0, 0, 8, 8)).setTo(cv::Scalar(255, 255, 255));  // left half white
  std::vector<uchar> jpg = encode(".jpg", bgr);
  REQUIRE(jpg.size() > 2);
  std::vector<uchar> seg = exif_orientation_segment(6);  // rotate 90 degrees clockwise
  jpg.insert(jpg.begin() + 2, seg.begin(), seg.end());
  cv::Mat rgb = io::decode_image_rgb(jpg.data(), jpg.size(), "rot.jpg");
  CHECK(rgb.cols == 8);
  CHECK(rgb.rows == 16);
  // Clockwise rotation moves the left (white) half to the top.
  CHECK(rgb.at<cv::Vec3b>(2, 4)[0] > 200);
  CHECK(rgb.at<cv::Vec3b>(13, 4)[0] < 50);
}

TEST_CASE("save_png writes atomically and round trips", "[io][image]") {
  cv::Mat rgb(4, 5, CV_8UC3);
  cv::randu(rgb, 0, 256);
  std::string p = tmp_path("sub/dir/out.png");
  std::filesystem::remove_all(tmp_path("sub"));
  io::save_png(p, rgb);
  cv::Mat before = rgb.clone();
  io::save_png(p, rgb);
  CHECK(cv::norm(rgb, before, cv::NORM_INF) == 0);  // the caller's image is untouched
  cv::Mat back = io::load_image_rgb(p);
  CHECK(cv::norm(back, rgb, cv::NORM_INF) == 0);
  // RGBA keeps alpha in the file; gray stays gray.
  cv::Mat rgba(2, 2, CV_8UC4, cv::Scalar(1, 2, 3, 4));
  io::save_png(p, rgba);
  cv::Mat raw = cv::imread(p, cv::IMREAD_UNCHANGED);
  CHECK(raw.type() == CV_8UC4);
  CHECK(raw.at<cv::Vec4b>(0, 0) == cv::Vec4b(3, 2, 1, 4));
  // From a float tensor.
  torch::Tensor t = torch::full({3, 2, 3}, 0.5);
  io::save_png(p, io::tensor_to_image(t));
  CHECK(io::load_image_rgb(p).at<cv::Vec3b>(2, 1) == cv::Vec3b(128, 128, 128));
  CHECK_THROWS_AS(io::save_png(p, cv::Mat(2, 2, CV_32FC3)), mshape::Error);
  CHECK_THROWS_AS(io::save_png(p, cv::Mat()), mshape::Error);
  CHECK_THROWS_AS(io::tensor_to_image(torch::zeros({2, 2, 4})), mshape::Error);
}

TEST_CASE("load_image_rgb errors name the file", "[io][image][errors]") {
  std::string missing = tmp_path("missing.png");
  std::filesystem::remove(missing);
  CHECK(error_of([&] { io::load_image_rgb(missing); }).find("missing.png") != std::string::npos);

  std::string empty = tmp_path("empty.jpg");
  write_bytes(empty, {});
  CHECK(error_of([&] { io::load_image_rgb(empty); }) == empty + ": empty file, not an image");

  std::string text = tmp_path("notes.png");
  std::string s = "this is not an image\n";
  write_bytes(text, std::vector<uchar>(s.begin(), s.end()));
  CHECK(error_of([&] { io::load_image_rgb(text); }).find(text + ": not a readable image") == 0);

  cv::Mat bgr(32, 32, CV_8UC3, cv::Scalar(1, 2, 3));
  for (const char* ext : {".png", ".jpg"}) {
    std::vector<uchar> b = encode(ext, bgr);
    for (size_t n : {size_t(1), size_t(8), b.size() / 3}) {
      CAPTURE(ext, n);
      std::string msg = error_of([&] { io::decode_image_rgb(b.data(), n, "cut"); });
      // libjpeg may still decode a partial image (grey-filled); either way no crash.
      if (!msg.empty()) CHECK(msg.find("cut: ") == 0);
    }
  }
}

namespace {
std::vector<uchar> read_bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::vector<uchar>(std::istreambuf_iterator<char>(f), {});
}
}  // namespace

TEST_CASE("truncated copies of the committed samples are rejected, whole files load",
          "[io][image][errors]") {
  const std::string samples = std::string(MSHAPE_SOURCE_DIR) + "/data/samples";
  for (const std::string leaf :
       {"sample_2_walk.jpg", "sample_1_front.jpg", "masks/sample_3_side.png"}) {
    const std::string path = samples + "/" + leaf;
    const auto bytes = read_bytes(path);
    REQUIRE(bytes.size() > 2000);
    INFO(leaf);
    CHECK_NOTHROW(io::decode_image_rgb(bytes.data(), bytes.size(), path));
    const bool jpeg = leaf.find(".jpg") != std::string::npos;
    // Several cut points: inside the headers, in the entropy data, one byte short.
    const size_t kb3 = std::min<size_t>(3000, bytes.size() - 2);  // the "3 kB prefix"
    for (size_t n : {size_t(64), size_t(700), kb3, bytes.size() / 2, bytes.size() - 1}) {
      INFO("first " << n << " bytes");
      const std::string msg = mshape::test::error_of<mshape::Error>(
          [&] { io::decode_image_rgb(bytes.data(), n, "cut.img"); });
      CHECK(msg.find("cut.img") == 0);
      CHECK(msg.find('\n') == std::string::npos);
      if (n >= 700) CHECK(msg.find(jpeg ? "truncated JPEG" : "truncated PNG") != std::string::npos);
    }
  }
}

TEST_CASE("check_image_integrity: a flipped byte in JPEG entropy data or a PNG chunk is an error",
          "[io][image][errors]") {
  cv::Mat bgr(96, 128, CV_8UC3);
  cv::randu(bgr, 0, 255);
  auto jpg = encode(".jpg", bgr);
  auto png = encode(".png", bgr);
  CHECK_NOTHROW(io::check_image_integrity(jpg.data(), jpg.size(), "ok.jpg"));
  CHECK_NOTHROW(io::check_image_integrity(png.data(), png.size(), "ok.png"));
  png[png.size() / 2] ^= 0x40;
  CHECK(mshape::test::error_of<mshape::Error>([&] {
          io::check_image_integrity(png.data(), png.size(), "bad.png");
        }).find("CRC") != std::string::npos);
  // A marker in the middle of the scan (0xFF 0xD9 = EOI) ends it early: libjpeg warns.
  jpg[jpg.size() / 2] = 0xff;
  jpg[jpg.size() / 2 + 1] = 0xd9;
  CHECK(mshape::test::error_of<mshape::Error>([&] {
          io::check_image_integrity(jpg.data(), jpg.size(), "bad.jpg");
        }).find("bad.jpg: corrupt or truncated JPEG") == 0);
  // Formats other than JPEG and PNG are not checked here.
  const uint8_t bmp[4] = {'B', 'M', 0, 0};
  CHECK_NOTHROW(io::check_image_integrity(bmp, 4, "x.bmp"));
}
