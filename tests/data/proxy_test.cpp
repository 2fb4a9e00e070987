#include <catch2/catch.hpp>

#include <cmath>

#include <torch/torch.h>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "testing/fixtures.h"
#include "data/proxy.h"
#include "data/ssp3d.h"
#include "io/image.h"
#include <opencv2/imgproc.hpp>

#include "test_util.h"

using namespace mshape;
using namespace mshape::data;
using Catch::Matchers::Contains;

namespace {

// Peak (u, v) of heatmap k in the continuous frame (pixel centre = +0.5).
void peak(const Proxy& p, int k, double* u, double* v, float* value) {
  const int R = p.resolution;
  const float* hm = p.data.data() + size_t(1 + k) * R * R;
  int best = 0;
  for (int i = 1; i < R * R; ++i)
    if (hm[i] > hm[best]) best = i;
  *u = best % R + 0.5;
  *v = best / R + 0.5;
  *value = hm[best];
}

float heat_sum(const Proxy& p, int k) {
  const int R = p.resolution;
  const float* hm = p.data.data() + size_t(1 + k) * R * R;
  double s = 0;
  for (int i = 0; i < R * R; ++i) s += hm[i];
  return float(s);
}

}  // namespace

TEST_CASE("proxy: square crop maps the box onto the output", "[data][proxy]") {
  const CropTransform t = square_crop(300.0, 200.0, 120.0, 256);
  double u, v;
  t.apply(300.0, 200.0, &u, &v);
  CHECK(u == Approx(128.0));
  CHECK(v == Approx(128.0));
  t.apply(240.0, 140.0, &u, &v);  // top-left corner of the box
  CHECK(u == Approx(0.0).margin(1e-9));
  CHECK(v == Approx(0.0).margin(1e-9));
  t.apply(360.0, 260.0, &u, &v);
  CHECK(u == Approx(256.0));
  CHECK(v == Approx(256.0));
  double x, y;
  t.invert(u, v, &x, &y);
  CHECK(x == Approx(360.0));
  CHECK(y == Approx(260.0));
  CHECK_THROWS_WITH(square_crop(0, 0, 0, 256), Contains("side must be > 0"));
}

TEST_CASE("proxy: heatmaps peak at the cropped joints, low confidence zeroed", "[data][proxy]") {
  // A 400x300 (W x H) source with a person box; joints spread over the box.
  cv::Mat sil = cv::Mat::zeros(300, 400, CV_8UC1);
  sil(cv::Rect(150, 60, 100, 180)).setTo(255);  // cols [150,250), rows [60,240)
  float joints[17 * 3];
  for (int k = 0; k < 17; ++k) {
    joints[3 * k] = float(155.3 + 5.1 * k);
    joints[3 * k + 1] = float(70.7 + 9.7 * k);
    joints[3 * k + 2] = 0.9f;
  }
  joints[3 * 4 + 2] = 0.02f;   // below the 0.025 threshold
  joints[3 * 9 + 2] = 0.025f;  // exactly at it: kept
  joints[3 * 16] = -500.f;     // far outside the crop
  ProxyOptions opt;            // 256², sigma 4
  const double cx = 200.0, cy = 150.0, side = 180.0 * opt.bbox_scale;
  const Proxy p = make_proxy(sil, joints, square_crop(cx, cy, side, 256), opt);
  REQUIRE(p.data.size() == size_t(18) * 256 * 256);
  for (int k = 0; k < 17; ++k) {
    INFO("joint " << k);
    const double eu = (joints[3 * k] - cx) * 256.0 / side + 128.0;
    const double ev = (joints[3 * k + 1] - cy) * 256.0 / side + 128.0;
    CHECK(p.joints[size_t(2 * k)] == Approx(eu).margin(1e-3));
    CHECK(p.joints[size_t(2 * k + 1)] == Approx(ev).margin(1e-3));
    if (k == 4 || k == 16) {
      CHECK(p.visible[size_t(k)] == 0);
      CHECK(heat_sum(p, k) == 0.f);
      continue;
    }
    CHECK(p.visible[size_t(k)] == 1);
    double u, v;
    float val;
    peak(p, k, &u, &v, &val);
    CHECK(std::abs(u - eu) <= 1.0);
    CHECK(std::abs(v - ev) <= 1.0);
    CHECK(val > 0.9f);
  }
  // Silhouette channel: the box maps to cols/rows (x - cx) * 256 / side + 128.
  auto sil_at = [&](double x, double y) {
    const double u = (x - cx) * 256.0 / side + 128.0, v = (y - cy) * 256.0 / side + 128.0;
    return p.data[size_t(int(v)) * 256 + size_t(int(u))];
  };
  CHECK(sil_at(200, 150) == 1.f);
  CHECK(sil_at(152, 62) == 1.f);
  CHECK(sil_at(147, 150) == 0.f);
  CHECK(sil_at(200, 243) == 0.f);
  // The same with a 0/1 mask and at another resolution (sigma scales).
  cv::Mat sil01 = sil / 255;
  ProxyOptions o128 = opt;
  o128.resolution = 128;
  const Proxy q = make_proxy(sil01, joints, square_crop(cx, cy, side, 128), o128);
  double area_p = 0, area_q = 0;
  for (int k = 0; k < 256 * 256; ++k) area_p += p.data[size_t(k)];
  for (int k = 0; k < 128 * 128; ++k) area_q += q.data[size_t(k)];
  CHECK(area_q * 4 == Approx(area_p).epsilon(0.05));
  double u, v;
  float val;
  peak(q, 0, &u, &v, &val);
  CHECK(std::abs(u - q.joints[0]) <= 1.0);
  CHECK(std::abs(v - q.joints[1]) <= 1.0);
  const at::Tensor t = stack_proxies({p, p});
  CHECK(t.sizes() == at::IntArrayRef({2, 18, 256, 256}));
  CHECK(t[1][0].sum().item<float>() == Approx(t[0][0].sum().item<float>()));
  CHECK_THROWS_WITH(stack_proxies({p, q}), Contains("resolution"));
}

TEST_CASE("proxy: from the SSP-3D fixture's own silhouettes and joints", "[data][proxy]") {
  test::TempDir dir;
  Ssp3dFixtureOptions fo;
  fo.images_per_subject = {2, 2};
  fo.seed = 3;
  fo.low_confidence_prob = 0.3;
  fo.write_images = false;
  write_ssp3d_fixture(dir.sub("ssp3d"), test::test_model(), fo);
  Ssp3dOptions so;
  so.root = dir.sub("ssp3d");
  const Ssp3dDataset d = load_ssp3d(so);
  ProxyOptions opt;
  int dropped = 0, drawn = 0;
  for (int64_t i = 0; i < d.size(); ++i) {
    const Proxy p = ssp3d_proxy(d, i, opt);
    const float* j = d.joints2d.data_ptr<float>() + i * 17 * 3;
    const float row = d.bbox_centres[i][0].item<float>(), col = d.bbox_centres[i][1].item<float>();
    const double side = d.bbox_whs[i].item<float>() * 1.2;
    // The silhouette's tight box fills 1/1.2 of the crop along its long side.
    double sil_sum = 0;
    for (int k = 0; k < 256 * 256; ++k) sil_sum += p.data[size_t(k)];
    CHECK(sil_sum > 1000);
    for (int k = 0; k < 17; ++k) {
      const double eu = (j[3 * k] - col) * 256.0 / side + 128.0;
      const double ev = (j[3 * k + 1] - row) * 256.0 / side + 128.0;
      if (j[3 * k + 2] < 0.025f) {
        CHECK(p.visible[size_t(k)] == 0);
        CHECK(heat_sum(p, k) == 0.f);
        ++dropped;
        continue;
      }
      REQUIRE(p.visible[size_t(k)] == 1);
      ++drawn;
      double u, v;
      float val;
      peak(p, k, &u, &v, &val);
      CHECK(std::abs(u - eu) <= 1.0);
      CHECK(std::abs(v - ev) <= 1.0);
    }
  }
  CHECK(dropped > 0);
  CHECK(drawn > 0);
}

TEST_CASE("proxy: supersample gives the covered fraction of a downscaled mask", "[data][proxy]") {
  // A disc of radius 100 px in a 512² mask, cropped to 32² (scale 1/8).
  cv::Mat mask = cv::Mat::zeros(512, 512, CV_8UC1);
  cv::circle(mask, cv::Point(256, 256), 100, cv::Scalar(255), -1, cv::LINE_8);
  ProxyOptions o;
  o.resolution = 32;
  o.supersample = 4;
  const CropTransform crop = square_crop(256, 256, 256, 32);
  std::array<float, 51> joints{};
  Proxy p = make_proxy(mask, joints.data(), crop, o);
  double area = 0;
  int partial = 0;
  for (int i = 0; i < 32 * 32; ++i) {
    const float c = p.data[i];
    REQUIRE(c >= 0.f);
    REQUIRE(c <= 1.f);
    area += c;
    partial += c > 0.f && c < 1.f;
  }
  // π (100/8)² ≈ 490.9 crop pixels.
  CHECK(area == Approx(490.9).epsilon(0.02));
  CHECK(partial > 30);
  o.supersample = 9;
  CHECK_THROWS_WITH(make_proxy(mask, joints.data(), crop, o), Contains("supersample"));
}
