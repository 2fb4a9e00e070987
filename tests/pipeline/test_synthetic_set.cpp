#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>

#include "core/error.h"
#include "eval_fixtures.h"
#include "io/npy.h"
#include "pipeline/synthetic_set.h"

namespace p = mshape::pipeline;
namespace t = mshape::pipeline::test;
using Catch::Contains;

namespace {
p::SyntheticSetOptions tiny_set(uint64_t seed = 0) {
  p::SyntheticSetOptions o;
  o.num_bodies = 3;
  o.threads = 1;
  o.synth.seed = seed;
  o.synth.encoding.resolution = 64;
  return o;
}
}  // namespace

TEST_CASE("synthetic set: deterministic, complete, views facing front/back/left/right",
          "[pipeline][synthetic_set]") {
  t::TempDir dir;
  auto body = t::load_body();
  p::write_synthetic_set(dir.sub("a"), tiny_set(), body, t::body_file());
  p::write_synthetic_set(dir.sub("b"), tiny_set(), body, t::body_file());
  p::write_synthetic_set(dir.sub("c"), tiny_set(1), body, t::body_file());
  const auto a = p::load_synthetic_set(dir.sub("a"));
  const auto b = p::load_synthetic_set(dir.sub("b"));
  const auto c = p::load_synthetic_set(dir.sub("c"));
  CHECK(a.num_bodies == 3);
  CHECK(a.resolution == 64);
  CHECK(a.num_images() == 12);
  CHECK(a.num_vertices == body->num_vertices());
  CHECK(torch::equal(a.betas, b.betas));
  CHECK(torch::equal(a.poses, b.poses));
  CHECK(torch::equal(a.joints2d.nan_to_num(-1), b.joints2d.nan_to_num(-1)));
  CHECK(torch::equal(a.silhouettes[0], b.silhouettes[0]));
  CHECK(torch::equal(a.silhouettes[1], b.silhouettes[1]));
  CHECK(!torch::equal(a.betas, c.betas));
  // One shape per body, one pose per view, β ~ N(0, 2.25).
  CHECK(a.betas.sizes() == torch::IntArrayRef({3, 10}));
  CHECK(!torch::equal(a.poses[0][0].slice(0, 3), a.poses[0][1].slice(0, 3)));
  // Global orientation = the view's yaw exactly (no lean by default).
  for (int v = 0; v < p::kNumViews; ++v) {
    const auto g = a.poses[0][v].slice(0, 0, 3);
    CHECK(std::abs(g.norm().item<double>() - std::abs(p::kViewYaw[v])) < 1e-5);
    CHECK(std::abs(g[0].item<float>()) < 1e-6);
    CHECK(std::abs(g[2].item<float>()) < 1e-6);
  }
  // Front view: the person's left shoulder (COCO 5) is on the image's right;
  // back view: on its left (clean targets, every body).
  for (int bi = 0; bi < 3; ++bi) {
    const auto j = a.target_joints2d[bi];  // [4,2,17,2]
    CHECK(j[0][0][5][0].item<float>() > j[0][0][6][0].item<float>());
    CHECK(j[1][0][5][0].item<float>() < j[1][0][6][0].item<float>());
  }
  // The clean silhouettes are people; corruption changed something.
  int64_t clean_px = 0;
  for (int64_t i = 0; i < a.num_images(); ++i) {
    const auto s = p::synthetic_silhouette(a, 0, i);
    for (auto x : s) clean_px += x;
  }
  CHECK(clean_px > 12 * 100);
  CHECK(!torch::equal(a.silhouettes[0], a.silhouettes[1]));
}

TEST_CASE("synthetic set: proxies at the stored and at other resolutions",
          "[pipeline][synthetic_set]") {
  t::TempDir dir;
  auto body = t::load_body();
  p::write_synthetic_set(dir.path, tiny_set(), body);
  const auto s = p::load_synthetic_set(dir.path);
  mshape::encoding::ProxyEncoding po;
  po.resolution = 64;
  for (int variant = 0; variant < 2; ++variant) {
    const auto x = p::make_synthetic_proxies(s, variant, 2, 5, po);
    REQUIRE(x.sizes() == torch::IntArrayRef({5, 18, 64, 64}));
    for (int k = 0; k < 5; ++k) {
      const auto sil = p::synthetic_silhouette(s, variant, 2 + k);
      const auto want = torch::from_blob(const_cast<uint8_t*>(sil.data()), {64, 64}, torch::kUInt8)
                            .to(torch::kFloat);
      CHECK(torch::equal(x[k][0], want));
      for (int q = 0; q < 17; ++q) {
        const int64_t img = 2 + k;
        const bool drawn = s.visibility[img / 4][img % 4][variant][q].item<uint8_t>() != 0;
        const auto hm = x[k][1 + q];
        if (!drawn) {
          CHECK(hm.abs().max().item<float>() == 0.0f);
          continue;
        }
        const float u = s.joints2d[img / 4][img % 4][variant][q][0].item<float>();
        const float v = s.joints2d[img / 4][img % 4][variant][q][1].item<float>();
        if (u < 1 || v < 1 || u > 63 || v > 63) continue;
        const int64_t arg = hm.argmax().item<int64_t>();
        CHECK(std::abs(double(arg % 64) + 0.5 - u) <= 1.0);
        CHECK(std::abs(double(arg / 64) + 0.5 - v) <= 1.0);
      }
    }
  }
  // Soft silhouettes (supersample 2 from the 64² store at 32²): each pixel is
  // the covered fraction of its 2x2 block, exactly.
  po.resolution = 32;
  po.supersample = 2;
  const auto soft = p::make_synthetic_proxies(s, 0, 0, 12, po);
  for (int64_t i = 0; i < 12; ++i) {
    const auto sil = p::synthetic_silhouette(s, 0, i);
    const auto full =
        torch::from_blob(const_cast<uint8_t*>(sil.data()), {1, 1, 64, 64}, torch::kUInt8)
            .to(torch::kFloat);
    const auto want = torch::avg_pool2d(full, 2).view({32, 32});
    CHECK(torch::allclose(soft[i][0], want, 0, 1e-6));
  }
  CHECK(((soft.select(1, 0) > 0) & (soft.select(1, 0) < 1)).any().item<bool>());
  po.supersample = 1;
  const auto half = p::make_synthetic_proxies(s, 1, 0, 12, po);
  CHECK(half.sizes() == torch::IntArrayRef({12, 18, 32, 32}));
  CHECK(half.select(1, 0).sum().item<float>() > 0);
  CHECK_THROWS_WITH(p::make_synthetic_proxies(s, 0, 10, 5, po), Contains("out of range"));
  CHECK_THROWS_WITH(
      p::load_synthetic_set(dir.sub("missing")),
      Contains("missing/meta.json: not found") && Contains("eval --dataset synthetic"));
}

TEST_CASE("synthetic set: synth.framing frames every view by the person's box, as the front end",
          "[pipeline][synthetic_set]") {
  t::TempDir dir;
  auto body = t::load_body();
  p::SyntheticSetOptions o = tiny_set();
  o.synth.framing.enabled = true;
  o.synth.framing.bbox_scale = 1.3;  // the camera draw leaves people ~40 px tall at 64²
  o.synth.framing.scale_jitter = 0;
  o.synth.framing.centre_jitter = 0;
  p::write_synthetic_set(dir.sub("framed"), o, body);
  p::write_synthetic_set(dir.sub("plain"), tiny_set(), body);
  const auto f = p::load_synthetic_set(dir.sub("framed"));
  const auto plain = p::load_synthetic_set(dir.sub("plain"));
  // The same bodies, poses and translations: framing draws only its jitter.
  CHECK(torch::equal(f.betas, plain.betas));
  CHECK(torch::equal(f.poses, plain.poses));
  CHECK(torch::equal(f.cam_t, plain.cam_t));
  CHECK(!torch::equal(f.silhouettes[0], plain.silhouettes[0]));
  const int R = 64;
  const double side_want = R / 1.3;
  for (int64_t i = 0; i < f.num_images(); ++i) {
    INFO("image " << i);
    // Box of the clean silhouette and the in-image target joints (the rule of
    // encoding::person_box): side R / bbox_scale, centred in the crop.
    const auto sil = p::synthetic_silhouette(f, 0, i);
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (int y = 0; y < R; ++y)
      for (int x = 0; x < R; ++x)
        if (sil[size_t(y) * R + x]) {
          x0 = std::min<double>(x0, x), x1 = std::max<double>(x1, x + 1);
          y0 = std::min<double>(y0, y), y1 = std::max<double>(y1, y + 1);
        }
    const auto j = f.target_joints2d[i / 4][i % 4][0];  // [17,2]
    for (int k = 0; k < 17; ++k) {
      const double u = j[k][0].item<float>(), v = j[k][1].item<float>();
      if (!(u >= 0 && u < R && v >= 0 && v < R)) continue;
      x0 = std::min(x0, u), x1 = std::max(x1, u), y0 = std::min(y0, v), y1 = std::max(y1, v);
    }
    // Within the base render's pixel quantisation, magnified by the framing.
    CHECK(std::max(x1 - x0, y1 - y0) == Approx(side_want).margin(2.5));
    CHECK(0.5 * (x0 + x1) == Approx(R / 2.0).margin(2.0));
    CHECK(0.5 * (y0 + y1) == Approx(R / 2.0).margin(2.0));
    // The stored camera is the framed one (its focal length is zoomed).
    const auto cam = f.camera[i / 4][i % 4][0];  // fx, fy, cx, cy
    CHECK(cam[0].item<float>() != plain.camera[i / 4][i % 4][0][0].item<float>());
  }
}
