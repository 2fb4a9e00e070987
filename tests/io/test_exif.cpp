// io/exif.h: the EXIF focal lengths of a JPEG, against hand-written EXIF
// blocks in both byte orders, and the cases that must give "absent".

#include <catch2/catch.hpp>

#include <opencv2/imgcodecs.hpp>

#include <vector>

#include "common/test_support.h"
#include "io/exif.h"
#include "io/image.h"

namespace io = mshape::io;

namespace {

std::vector<uchar> plain_jpeg() {
  cv::Mat bgr(12, 20, CV_8UC3, cv::Scalar(40, 120, 200));
  std::vector<uchar> out;
  REQUIRE(cv::imencode(".jpg", bgr, out));
  return out;
}

std::vector<uchar> with_segment(const std::vector<uchar>& seg) {
  auto jpg = plain_jpeg();
  jpg.insert(jpg.begin() + 2, seg.begin(), seg.end());  // right after SOI
  return jpg;
}

}  // namespace

TEST_CASE("read_exif_camera: FocalLengthIn35mmFilm and FocalLength, either byte order",
          "[io][exif]") {
  for (const bool big : {false, true}) {
    INFO("big endian " << big);
    const auto jpg = with_segment(mshape::test::exif_focal_segment(26, 423, 100, big));
    const auto cam = io::read_exif_camera(jpg.data(), jpg.size());
    CHECK(cam.focal_35mm == 26.0);
    CHECK(cam.focal_mm == Approx(4.23).epsilon(1e-12));
    // The image still decodes as before.
    CHECK(io::decode_image_rgb(jpg.data(), jpg.size(), "exif.jpg").cols == 20);
  }
  SECTION("only one of the two tags") {
    const auto a = with_segment(mshape::test::exif_focal_segment(50, 0, 0, false));
    CHECK(io::read_exif_camera(a.data(), a.size()).focal_35mm == 50.0);
    CHECK(io::read_exif_camera(a.data(), a.size()).focal_mm == 0.0);
    const auto b = with_segment(mshape::test::exif_focal_segment(0, 35, 1, true));
    CHECK(io::read_exif_camera(b.data(), b.size()).focal_35mm == 0.0);
    CHECK(io::read_exif_camera(b.data(), b.size()).focal_mm == 35.0);
  }
}

TEST_CASE("read_exif_camera: no EXIF, other formats and damaged blocks give absent, never throw",
          "[io][exif][errors]") {
  auto absent = [](const std::vector<uchar>& b) {
    const auto cam = io::read_exif_camera(b.data(), b.size());
    return cam.focal_35mm == 0 && cam.focal_mm == 0;
  };
  CHECK(absent(plain_jpeg()));
  // EXIF without focal tags (the orientation-only block).
  CHECK(absent(with_segment(mshape::test::exif_orientation_segment(1))));
  // A PNG, nothing, a few bytes.
  {
    cv::Mat bgr(4, 4, CV_8UC3, cv::Scalar(1, 2, 3));
    std::vector<uchar> png;
    REQUIRE(cv::imencode(".png", bgr, png));
    CHECK(absent(png));
  }
  CHECK(io::read_exif_camera(nullptr, 0).focal_35mm == 0);
  CHECK(absent({0xFF, 0xD8}));
  // A bare EXIF block (no JPEG around it) is not a photo.
  {
    auto seg = mshape::test::exif_focal_segment(26, 423, 100, false);
    CHECK(absent(std::vector<uchar>(seg.begin() + 4, seg.end())));
  }
  // Damaged: every cut of the EXIF segment, and offsets pointing past its end.
  const auto seg = mshape::test::exif_focal_segment(26, 423, 100, false);
  const auto whole = with_segment(seg);
  for (size_t cut = 2; cut < 2 + seg.size(); ++cut) {
    const std::vector<uchar> head(whole.begin(), whole.begin() + long(cut));
    CHECK_NOTHROW(io::read_exif_camera(head.data(), head.size()));
  }
  auto bad = seg;
  bad[10 + 19] = 0xFF;  // the sub-IFD pointer (TIFF offset 18, little-endian 26):
  bad[10 + 20] = 0x7F;  // now 0x7FFF1A, far past the block
  CHECK(absent(with_segment(bad)));
  // A zero denominator and a zero 35 mm value ("unknown" in EXIF) read as absent.
  CHECK(absent(with_segment(mshape::test::exif_focal_segment(0, 35, 0, false))));
}
