// Proxies from a mask and joints (encoding/proxy.h): crop, silhouette,
// heatmaps, supersampling, batching.
#include <catch2/catch.hpp>

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "core/torch_api.h"
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "encoding/proxy.h"

#include "common/proxy_heatmaps.h"

using namespace mshape::encoding;
using Catch::Matchers::Contains;

TEST_CASE("encoding: heatmaps peak at the cropped joints, low confidence zeroed", "[encoding]") {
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
  const ProxyEncoding enc;     // 256², sigma 4
  const ProxyInputOptions in;
  const double cx = 200.0, cy = 150.0, side = 180.0 * in.bbox_scale;
  const Proxy p = make_proxy(sil, joints, square_crop(cx, cy, side, 256), enc, in);
  REQUIRE(p.data.size() == size_t(18) * 256 * 256);
  for (int k = 0; k < 17; ++k) {
    INFO("joint " << k);
    const double eu = (joints[3 * k] - cx) * 256.0 / side + 128.0;
    const double ev = (joints[3 * k + 1] - cy) * 256.0 / side + 128.0;
    CHECK(p.joints[size_t(2 * k)] == Approx(eu).margin(1e-3));
    CHECK(p.joints[size_t(2 * k + 1)] == Approx(ev).margin(1e-3));
    if (k == 4 || k == 16) {
      CHECK(p.visible[size_t(k)] == 0);
      CHECK(mshape::test::heatmap_sum(p, k) == 0.f);
      continue;
    }
    CHECK(p.visible[size_t(k)] == 1);
    double u, v;
    float val;
    mshape::test::heatmap_peak(p, k, &u, &v, &val);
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
  ProxyEncoding e128 = enc;
  e128.resolution = 128;
  const Proxy q = make_proxy(sil01, joints, square_crop(cx, cy, side, 128), e128, in);
  double area_p = 0, area_q = 0;
  for (int k = 0; k < 256 * 256; ++k) area_p += p.data[size_t(k)];
  for (int k = 0; k < 128 * 128; ++k) area_q += q.data[size_t(k)];
  CHECK(area_q * 4 == Approx(area_p).epsilon(0.05));
  double u, v;
  float val;
  mshape::test::heatmap_peak(q, 0, &u, &v, &val);
  CHECK(std::abs(u - q.joints[0]) <= 1.0);
  CHECK(std::abs(v - q.joints[1]) <= 1.0);
  const at::Tensor t = stack_proxies({p, p});
  CHECK(t.sizes() == at::IntArrayRef({2, 18, 256, 256}));
  CHECK(t[1][0].sum().item<float>() == Approx(t[0][0].sum().item<float>()));
  CHECK_THROWS_WITH(stack_proxies({p, q}), Contains("resolution"));
}

TEST_CASE("encoding: supersample gives the covered fraction of a downscaled mask", "[encoding]") {
  // A disc of radius 100 px in a 512² mask, cropped to 32² (scale 1/8).
  cv::Mat mask = cv::Mat::zeros(512, 512, CV_8UC1);
  cv::circle(mask, cv::Point(256, 256), 100, cv::Scalar(255), -1, cv::LINE_8);
  ProxyEncoding o;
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

TEST_CASE("encoding: draw_proxy writes the coverage and truncated heatmaps", "[encoding]") {
  const int W = 32, H = 24;
  std::vector<uint8_t> sil(size_t(W) * H, 0);
  std::vector<float> cover(size_t(W) * H, 0.f);
  for (int i = 0; i < W * H; ++i) {
    sil[size_t(i)] = i % 3 == 0;
    cover[size_t(i)] = float(i % 5) / 4.f;
  }
  std::array<float, 34> joints{};
  std::array<uint8_t, 17> visible{};
  for (int k = 0; k < 17; ++k) {
    joints[size_t(2 * k)] = 4.3f + k;
    joints[size_t(2 * k + 1)] = 3.6f + 0.5f * k;
    visible[size_t(k)] = k != 5;
  }
  joints[2 * 7] = -100.f;  // visible but far outside: nothing drawn
  ProxyPlanes planes;
  planes.width = W;
  planes.height = H;
  planes.silhouette = sil.data();
  planes.joints = joints.data();
  planes.visible = visible.data();
  const double sigma = 1.5, truncate = 2.0;
  std::vector<float> out(size_t(kNumChannels) * W * H, -1.f);
  draw_proxy(planes, sigma, truncate, out.data());
  for (int i = 0; i < W * H; ++i) REQUIRE(out[size_t(i)] == float(sil[size_t(i)]));
  for (int k = 0; k < 17; ++k) {
    INFO("joint " << k);
    const float* hm = out.data() + size_t(1 + k) * W * H;
    for (int r = 0; r < H; ++r)
      for (int c = 0; c < W; ++c) {
        const double du = c + 0.5 - joints[size_t(2 * k)], dv = r + 0.5 - joints[size_t(2 * k + 1)];
        const bool inside = std::abs(du) <= truncate * sigma && std::abs(dv) <= truncate * sigma;
        const double want =
            visible[size_t(k)] && inside ? std::exp(-(du * du + dv * dv) / (2 * sigma * sigma)) : 0;
        REQUIRE(hm[size_t(r) * W + c] == Approx(want).margin(1e-6));
      }
  }
  // With coverage, channel 0 is the coverage.
  planes.coverage = cover.data();
  draw_proxy(planes, sigma, truncate, out.data());
  for (int i = 0; i < W * H; ++i) REQUIRE(out[size_t(i)] == cover[size_t(i)]);
  CHECK_THROWS_WITH(draw_proxy(planes, 0.0, truncate, out.data()), Contains("sigma"));
}

TEST_CASE("encoding: one range check, errors name the key", "[encoding]") {
  const ProxyEncoding ok;
  CHECK_NOTHROW(ok.check());
  auto bad = [](void (*edit)(ProxyEncoding&), const char* key) {
    ProxyEncoding e;
    edit(e);
    INFO(key);
    CHECK_THROWS_WITH(e.check(), Contains(std::string(key) + ": must be"));
  };
  bad([](ProxyEncoding& e) { e.resolution = 15; }, "resolution");
  bad([](ProxyEncoding& e) { e.resolution = 4097; }, "resolution");
  bad([](ProxyEncoding& e) { e.heatmap_sigma = 0; }, "heatmap_sigma");
  bad([](ProxyEncoding& e) { e.heatmap_truncate = -1; }, "heatmap_truncate");
  bad([](ProxyEncoding& e) { e.supersample = 0; }, "supersample");
  bad([](ProxyEncoding& e) { e.supersample = 9; }, "supersample");
  ProxyEncoding edge;
  edge.resolution = 16;
  edge.supersample = 8;
  CHECK_NOTHROW(edge.check());
  ProxyInputOptions in;
  in.bbox_scale = 0;
  CHECK_THROWS_WITH(in.check(), Contains("bbox_scale: must be"));
  in = ProxyInputOptions{};
  in.joint_threshold = 1.5;
  CHECK_THROWS_WITH(in.check(), Contains("joint_threshold: must be"));
  // make_proxy checks both, and that the crop is at the encoding's resolution.
  const cv::Mat mask = cv::Mat::ones(20, 20, CV_8UC1);
  std::array<float, 51> joints{};
  ProxyEncoding e32;
  e32.resolution = 32;
  CHECK_THROWS_WITH(make_proxy(mask, joints.data(), square_crop(10, 10, 20, 64), e32),
                    Contains("crop resolution"));
  e32.resolution = 8;
  CHECK_THROWS_WITH(make_proxy(mask, joints.data(), square_crop(10, 10, 20, 8), e32),
                    Contains("resolution: must be in [16,4096]"));
}

TEST_CASE("encoding: mirror_proxies draws the mirror image, zoom_proxies scales about the centre",
          "[encoding]") {
  // An asymmetric person: a box and an arm to the image's right; joints spread.
  const int W = 300, H = 240;
  cv::Mat sil = cv::Mat::zeros(H, W, CV_8UC1);
  sil(cv::Rect(120, 40, 60, 170)).setTo(255);
  sil(cv::Rect(180, 70, 50, 12)).setTo(255);
  float joints[17 * 3], mirrored[17 * 3];
  for (int k = 0; k < 17; ++k) {
    joints[3 * k] = float(125.3 + 6.1 * k);
    joints[3 * k + 1] = float(50.7 + 8.9 * k);
    joints[3 * k + 2] = k == 3 ? 0.0f : 0.9f;  // l-ear not drawn: its partner's channel must be empty
  }
  // The mirror image: x -> W - x (continuous pixel frame), left and right swap.
  cv::Mat sil_m;
  cv::flip(sil, sil_m, 1);
  for (int k = 0; k < 17; ++k) {
    const int s = kCocoMirror[k];
    mirrored[3 * k] = float(W) - joints[3 * s];
    mirrored[3 * k + 1] = joints[3 * s + 1];
    mirrored[3 * k + 2] = joints[3 * s + 2];
  }
  ProxyEncoding enc;
  enc.resolution = 64;
  const double side = 200.0;
  const auto x = stack_proxies({make_proxy(sil, joints, square_crop(150.0, 120.0, side, 64), enc)});
  const auto xm =
      stack_proxies({make_proxy(sil_m, mirrored, square_crop(W - 150.0, 120.0, side, 64), enc)});
  const auto m = mirror_proxies(x);
  CHECK((m.slice(1, 1) - xm.slice(1, 1)).abs().max().item<float>() < 1e-5f);
  CHECK((m.select(1, 0) - xm.select(1, 0)).abs().max().item<float>() == 0.0f);
  CHECK(m.select(1, 1 + 4).abs().max().item<float>() == 0.0f);  // r-ear = the mirrored l-ear
  CHECK(torch::equal(mirror_proxies(m), x));                     // an involution
  CHECK_THROWS_WITH(mirror_proxies(torch::zeros({1, 3, 8, 8})), Contains("[B,18,H,W]"));

  // Zoom 1 is the identity; zoom z moves the joint at crop offset d from the
  // centre to z·d and scales the silhouette's area by z².
  CHECK((zoom_proxies(x, 1.0) - x).abs().max().item<float>() < 1e-5f);
  const double z = 1.15;
  const auto xz = zoom_proxies(x, z);
  const Proxy pz = [&] {
    Proxy p;
    p.resolution = 64;
    p.data.assign(xz.data_ptr<float>(), xz.data_ptr<float>() + xz.numel());
    return p;
  }();
  const Proxy p0 = make_proxy(sil, joints, square_crop(150.0, 120.0, side, 64), enc);
  for (int k : {0, 6, 10, 14}) {
    INFO("joint " << k);
    double u0, v0, u1, v1;
    float val;
    mshape::test::heatmap_peak(p0, k, &u0, &v0, &val);
    mshape::test::heatmap_peak(pz, k, &u1, &v1, &val);
    CHECK(u1 - 32.0 == Approx(z * (u0 - 32.0)).margin(1.0));
    CHECK(v1 - 32.0 == Approx(z * (v0 - 32.0)).margin(1.0));
  }
  const double a0 = x.select(1, 0).sum().item<double>(), a1 = xz.select(1, 0).sum().item<double>();
  CHECK(a1 / a0 == Approx(z * z).epsilon(0.05));
  CHECK_THROWS_WITH(zoom_proxies(x, 0.0), Contains("zoom must be in (0, 8]"));
}
