// Each augmentation at probability 1 does exactly what it says and at 0
// nothing; visibility rules; heatmaps on the joints.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/random.h"
#include "io/config.h"
#include "synth/augment.h"

namespace s = mshape::synth;

namespace {

// A W x W frame whose silhouette is a filled rectangle, parts striped by row
// (part = row * 24 / W), joints on a diagonal inside the body.
s::SampleFrame make_frame(int W = 256) {
  s::SampleFrame f;
  f.width = f.height = W;
  f.silhouette.assign(size_t(W) * W, 0);
  f.parts.assign(size_t(W) * W, -1);
  for (int y = W / 8; y < W - W / 8; ++y)
    for (int x = W / 4; x < W - W / 4; ++x) {
      f.silhouette[size_t(y) * W + x] = 1;
      f.parts[size_t(y) * W + x] = y * 24 / W;
    }
  for (int k = 0; k < s::kNumCoco; ++k) {
    f.joints[2 * k] = float(W / 4 + 8 + k * (W / 2 - 16) / 16.0 + 0.3);
    f.joints[2 * k + 1] = float(W / 8 + 8 + k * (W * 3 / 4 - 16) / 16.0 + 0.6);
  }
  return f;
}

int count_on(const std::vector<uint8_t>& v) {
  int n = 0;
  for (auto x : v) n += x;
  return n;
}

// make_frame() with its visibility computed (radius 8, 50 pixels, at 256²).
s::SampleFrame visible_frame() {
  s::SampleFrame f = make_frame();
  s::compute_visibility(f, 8, 50);
  return f;
}

}  // namespace

TEST_CASE("synth: augmentations at probability 0 change nothing", "[synth]") {
  s::SampleFrame f = visible_frame();
  const s::SampleFrame before = f;
  mshape::Rng rng(1);
  s::occlude_parts(f, 0.0, rng);
  s::occlusion_box(f, 0.0, 48, rng);
  s::half_image_occlusion(f, 0.0, rng);
  s::remove_joints(f, 0.0, rng);
  s::joint_noise(f, 0.0, rng);
  s::lr_swap(f, 0.0, rng);
  CHECK(f.silhouette == before.silhouette);
  CHECK(f.parts == before.parts);
  CHECK(f.occluders.empty());
  CHECK(f.visible == before.visible);
  CHECK(f.input_visible == before.input_visible);
  CHECK(f.input_joints == before.input_joints);
  CHECK(f.joints == before.joints);
  // All joints of this frame are inside the body and the image.
  for (int k = 0; k < s::kNumCoco; ++k) CHECK(before.visible[k] == 1);
}

TEST_CASE("synth: body-part occlusion removes exactly the chosen parts", "[synth]") {
  s::SampleFrame f = make_frame();
  const s::SampleFrame before = f;
  mshape::Rng rng(2);
  s::occlude_parts(f, 1.0, rng);
  CHECK(count_on(f.silhouette) == 0);
  for (int p = 0; p < s::kNumParts; ++p) CHECK(f.removed_parts[p] == 1);

  // At p = 0.5, removed parts lose all pixels, kept parts keep all.
  f = before;
  mshape::Rng rng2(5);
  s::occlude_parts(f, 0.5, rng2);
  int removed = 0;
  for (size_t i = 0; i < f.parts.size(); ++i) {
    const int l = before.parts[i];
    if (l < 0) continue;
    if (f.removed_parts[l]) {
      CHECK(f.silhouette[i] == 0);
      CHECK(f.parts[i] == -1);
    } else {
      CHECK(f.silhouette[i] == 1);
      CHECK(f.parts[i] == l);
    }
  }
  for (auto r : f.removed_parts) removed += r;
  CHECK(removed > 0);
  CHECK(removed < s::kNumParts);
  // A joint inside a removed part with no body left around it is invisible.
  s::compute_visibility(f, 8, 50);
  for (int k = 0; k < s::kNumCoco; ++k) {
    const int col = int(f.joints[2 * k]), row = int(f.joints[2 * k + 1]);
    int around = 0;
    for (int y = row - 8; y <= row + 8; ++y)
      for (int x = col - 8; x <= col + 8; ++x) around += f.silhouette[size_t(y) * 256 + x];
    CHECK(f.visible[k] == (around >= 50 ? 1 : 0));
  }
}

TEST_CASE("synth: occlusion box zeroes its rectangle and hides joints inside", "[synth]") {
  for (int W : {256, 128, 64}) {
    s::SampleFrame f = make_frame(W);
    const s::SampleFrame before = f;
    mshape::Rng rng(3 + W);
    s::occlusion_box(f, 1.0, 48, rng);
    REQUIRE(f.occluders.size() == 1);
    const s::Rect r = f.occluders[0];
    const int side = int(std::lround(48.0 * W / 256));
    CHECK(r.x1 - r.x0 <= side);
    CHECK(r.y1 - r.y0 <= side);
    if (r.x0 > 0 && r.x1 < W) CHECK(r.x1 - r.x0 == side);
    if (r.y0 > 0 && r.y1 < W) CHECK(r.y1 - r.y0 == side);
    for (int y = 0; y < W; ++y)
      for (int x = 0; x < W; ++x) {
        const size_t i = size_t(y) * W + x;
        if (r.contains(x + 0.5, y + 0.5)) {
          CHECK(f.silhouette[i] == 0);
        } else {
          CHECK(f.silhouette[i] == before.silhouette[i]);
        }
      }
    // Put joint 0 in the box centre and joint 1 far from it.
    f.joints[0] = float(0.5 * (r.x0 + r.x1));
    f.joints[1] = float(0.5 * (r.y0 + r.y1));
    s::compute_visibility(f, 8, 50);
    CHECK(f.visible[0] == 0);
    CHECK(f.input_visible[0] == 0);
  }
  // Many draws: the box always overlaps the silhouette's bounding box.
  for (int seed = 0; seed < 50; ++seed) {
    s::SampleFrame f = make_frame();
    mshape::Rng rng(seed);
    s::occlusion_box(f, 1.0, 48, rng);
    const s::Rect r = f.occluders.at(0);
    CHECK(r.x1 > 256 / 4);
    CHECK(r.x0 < 256 - 256 / 4);
  }
}

TEST_CASE("synth: half-image occlusion zeroes one half", "[synth]") {
  int seen[4] = {0, 0, 0, 0};
  for (int seed = 0; seed < 40; ++seed) {
    s::SampleFrame f = make_frame(64);
    const s::SampleFrame before = f;
    mshape::Rng rng(seed);
    s::half_image_occlusion(f, 1.0, rng);
    REQUIRE(f.occluders.size() == 1);
    const s::Rect r = f.occluders[0];
    CHECK((r.x1 - r.x0) * (r.y1 - r.y0) == 64 * 32);
    if (r.y1 == 32) ++seen[0];
    if (r.y0 == 32) ++seen[1];
    if (r.x1 == 32) ++seen[2];
    if (r.x0 == 32) ++seen[3];
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x) {
        const size_t i = size_t(y) * 64 + x;
        CHECK(f.silhouette[i] == (r.contains(x + 0.5, y + 0.5) ? 0 : before.silhouette[i]));
      }
    s::compute_visibility(f, 8, 50);
    for (int k = 0; k < s::kNumCoco; ++k)
      if (r.contains(f.joints[2 * k], f.joints[2 * k + 1])) CHECK(f.visible[k] == 0);
  }
  for (int q = 0; q < 4; ++q) CHECK(seen[q] > 0);
}

TEST_CASE("synth: joint removal, noise and L/R swap act on what they should", "[synth]") {
  s::SampleFrame f = visible_frame();
  const s::SampleFrame before = f;
  mshape::Rng rng(4);
  s::remove_joints(f, 1.0, rng);
  for (int k = 0; k < s::kNumCoco; ++k) {
    CHECK(f.visible[k] == 0);
    CHECK(f.input_visible[k] == 0);
  }

  f = before;
  s::joint_noise(f, 8.0, rng);
  double max_dev = 0;
  for (int k = 0; k < 2 * s::kNumCoco; ++k) {
    const double d = std::fabs(f.input_joints[k] - before.joints[k]);
    CHECK(d <= 8.0 + 1e-4);
    max_dev = std::max(max_dev, d);
  }
  CHECK(max_dev > 1.0);
  CHECK(f.joints == before.joints);  // targets unchanged
  CHECK(f.visible == before.visible);
  // At 64^2 the range scales to +-2 px.
  s::SampleFrame g = make_frame(64);
  s::compute_visibility(g, 8, 50);
  const auto g0 = g.input_joints;
  s::joint_noise(g, 8.0, rng);
  for (int k = 0; k < 2 * s::kNumCoco; ++k)
    CHECK(std::fabs(g.input_joints[k] - g0[k]) <= 2.0 + 1e-5);

  f = before;
  f.input_visible[5] = 0;  // l-shoulder hidden: its hidden state moves with it
  s::lr_swap(f, 1.0, rng);
  for (auto p : s::kLrSwapPairs) {
    const int a = p[0], b = p[1];
    CHECK(f.input_joints[2 * a] == before.joints[2 * b]);
    CHECK(f.input_joints[2 * a + 1] == before.joints[2 * b + 1]);
    CHECK(f.input_joints[2 * b] == before.joints[2 * a]);
  }
  CHECK(f.input_visible[6] == 0);
  CHECK(f.input_visible[5] == 1);
  for (int k = 0; k < 5; ++k) {  // face joints never swap
    CHECK(f.input_joints[2 * k] == before.joints[2 * k]);
  }
  CHECK(f.joints == before.joints);
  CHECK(f.visible == before.visible);
}

TEST_CASE("synth: joints outside the image are invisible", "[synth]") {
  s::SampleFrame f = make_frame(64);
  f.joints[0] = -0.5f;  // left of the image
  f.joints[2] = 64.0f;  // exactly on the right border: outside [0, W)
  f.joints[5] = 70.0f;  // below
  f.joints[6] = std::nanf("");
  s::compute_visibility(f, 8, 50);
  CHECK(f.visible[0] == 0);
  CHECK(f.visible[1] == 0);
  CHECK(f.visible[2] == 0);
  CHECK(f.visible[3] == 0);
  CHECK(f.visible[4] == 1);
}

TEST_CASE("synth: heatmaps peak on the joints, invisible ones are zero", "[synth]") {
  for (int W : {256, 64}) {
    s::SampleFrame f = make_frame(W);
    s::compute_visibility(f, 8, 50);
    f.input_visible[3] = 0;
    const double sigma = 4.0 * W / 256;
    std::vector<float> proxy(size_t(18) * W * W);
    mshape::encoding::draw_proxy(s::proxy_planes(f), sigma, 4.0, proxy.data());
    for (size_t i = 0; i < size_t(W) * W; ++i) CHECK(proxy[i] == float(f.silhouette[i]));
    for (int k = 0; k < s::kNumCoco; ++k) {
      const float* hm = proxy.data() + size_t(1 + k) * W * W;
      size_t arg = 0;
      float best = -1, sum = 0;
      for (size_t i = 0; i < size_t(W) * W; ++i) {
        sum += hm[i];
        if (hm[i] > best) {
          best = hm[i];
          arg = i;
        }
      }
      if (k == 3) {
        CHECK(sum == 0.f);
        continue;
      }
      const double pu = arg % W + 0.5, pv = arg / W + 0.5;
      CHECK(std::fabs(pu - f.input_joints[2 * k]) <= 1.0);
      CHECK(std::fabs(pv - f.input_joints[2 * k + 1]) <= 1.0);
      CHECK(best > 0.9f);
      // Mass of a unit Gaussian: 2 pi sigma^2 (pixel sampling, truncation at 4 sigma).
      CHECK(sum == Approx(2 * 3.14159265 * sigma * sigma).epsilon(0.02));
    }
  }
}

TEST_CASE("synth: augmentation options are validated", "[synth]") {
  s::AugmentOptions o;
  CHECK_NOTHROW(o.check());
  o.occlusion_box_prob = 1.5;
  CHECK_THROWS(o.check());
  o = s::AugmentOptions{};
  o.joint_noise = -1;
  CHECK_THROWS(o.check());
  // Paper defaults.
  s::AugmentOptions d;
  CHECK(d.part_occlusion_prob == 0.1);
  CHECK(d.occlusion_box_prob == 0.5);
  CHECK(d.occlusion_box_size == 48.0);
  CHECK(d.half_image_prob == 0.05);
  CHECK(d.joint_removal_prob == 0.1);
  CHECK(d.joint_noise == 8.0);
  CHECK(d.lr_swap_prob == 0.1);
}

// Segmentation errors (synth::mask_errors, MaskErrorOptions): what each kind
// does to the make_frame() rectangle (h = its 192-pixel height).
namespace {

bool subset(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {  // a ⊆ b
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i] && !b[i]) return false;
  return true;
}

}  // namespace

TEST_CASE("synth: segmentation errors are off by default and then draw nothing", "[synth]") {
  s::SampleFrame f = visible_frame();
  const s::SampleFrame before = f;
  const s::MaskErrorOptions o;
  CHECK_FALSE(o.active());
  mshape::Rng rng(3), untouched(3);
  s::mask_errors(f, o, 192, rng);
  CHECK(f.silhouette == before.silhouette);
  CHECK(rng.next_u64() == untouched.next_u64());
  CHECK(s::silhouette_height(f) == 192);
  // No person height (an empty silhouette): nothing to scale the errors by.
  s::MaskErrorOptions all;
  all.boundary_prob = all.holes.prob = all.blobs.prob = 1;
  s::mask_errors(f, all, 0, rng);
  CHECK(f.silhouette == before.silhouette);
}

TEST_CASE("synth: blurred boundaries grow the mask below τ = 0.5 and shrink it above",
          "[synth]") {
  for (double tau : {0.2, 0.8}) {
    s::SampleFrame f = visible_frame();
    const s::SampleFrame before = f;
    s::MaskErrorOptions o;
    o.boundary_prob = 1;
    o.sigma_min = 0.02;
    o.sigma_max = 0.05;
    o.threshold_min = o.threshold_max = tau;
    o.threshold_noise = 0;  // one τ everywhere: the mask only grows or only shrinks
    mshape::Rng rng(5);
    s::mask_errors(f, o, 192, rng);
    const int n0 = count_on(before.silhouette), n1 = count_on(f.silhouette);
    if (tau < 0.5) {
      CHECK(subset(before.silhouette, f.silhouette));
      CHECK(n1 > n0);
    } else {
      CHECK(subset(f.silhouette, before.silhouette));
      CHECK(n1 < n0);
    }
    // Input side only.
    CHECK(f.parts == before.parts);
    CHECK(f.joints == before.joints);
    CHECK(f.visible == before.visible);
  }
}

TEST_CASE("synth: segmentation errors keep a supersampled coverage consistent", "[synth]") {
  s::SampleFrame f = visible_frame();
  f.coverage.assign(f.silhouette.begin(), f.silhouette.end());
  s::MaskErrorOptions o;
  o.boundary_prob = o.holes.prob = o.blobs.prob = 1;
  mshape::Rng rng(7);
  s::mask_errors(f, o, 192, rng);
  for (size_t i = 0; i < f.coverage.size(); ++i) {
    REQUIRE(f.coverage[i] >= 0.f);
    REQUIRE(f.coverage[i] <= 1.f);
    REQUIRE((f.coverage[i] >= 0.5f) == (f.silhouette[i] != 0));
  }
}

TEST_CASE("synth: holes remove discs inside the person, blobs add discs on its edge", "[synth]") {
  const double h = 192;
  // make_frame()'s rectangle after mask_errors with only `holes` or `blobs` set.
  auto apply = [h](const s::MaskDiscOptions& holes, const s::MaskDiscOptions& blobs,
                   uint64_t seed) {
    s::SampleFrame f = make_frame();
    s::MaskErrorOptions o;
    o.holes = holes;
    o.blobs = blobs;
    mshape::Rng rng(seed);
    s::mask_errors(f, o, h, rng);
    return f;
  };
  const s::SampleFrame before = make_frame();
  const s::SampleFrame holed = apply({1, 3, 0.05}, {}, 11);
  CHECK(subset(holed.silhouette, before.silhouette));
  const int removed = count_on(before.silhouette) - count_on(holed.silhouette);
  // At least one disc of radius >= 0.025 h (~4.8 px: > 50 pixels), at most
  // three of radius 0.05 h.
  CHECK(removed > 50);
  CHECK(removed <= int(3 * M_PI * std::pow(0.05 * h + 1, 2)));

  const s::SampleFrame blobbed = apply({}, {1, 1, 0.05}, 13);
  CHECK(subset(before.silhouette, blobbed.silhouette));
  CHECK(count_on(blobbed.silhouette) > count_on(before.silhouette));
  // Every added pixel lies within one blob radius of the rectangle
  // [64,192) x [32,224).
  const int W = blobbed.width;
  for (int y = 0; y < W; ++y)
    for (int x = 0; x < W; ++x) {
      if (!blobbed.silhouette[size_t(y) * W + x] || before.silhouette[size_t(y) * W + x]) continue;
      const double dx = std::max({64 - x, 0, x - 191}), dy = std::max({32 - y, 0, y - 223});
      REQUIRE(std::hypot(dx, dy) <= 0.05 * h + 1.5);
    }
}

TEST_CASE("synth: the chain's other outputs do not depend on the segmentation errors",
          "[synth]") {
  s::AugmentOptions plain, noisy;
  noisy.mask.boundary_prob = noisy.mask.holes.prob = noisy.mask.blobs.prob = 1;
  s::SampleFrame a = make_frame(), b = make_frame();
  mshape::Rng ra(17), rb(17);
  s::augment(a, plain, ra);
  s::augment(b, noisy, rb);
  CHECK(a.joints == b.joints);
  CHECK(a.visible == b.visible);
  CHECK(a.input_joints == b.input_joints);
  CHECK(a.input_visible == b.input_visible);
  CHECK(a.parts == b.parts);
  CHECK(a.silhouette != b.silhouette);
}

TEST_CASE("synth: segmentation-error options are validated", "[synth]") {
  s::MaskErrorOptions o;
  CHECK_NOTHROW(o.check());
  o.holes.prob = 1.5;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("prob"));
  o = s::MaskErrorOptions{};
  o.threshold_min = 0.8;
  o.threshold_max = 0.6;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("threshold_min"));
  o = s::MaskErrorOptions{};
  o.sigma_min = -0.1;
  CHECK_THROWS(o.check());
  o = s::MaskErrorOptions{};
  o.sigma_min = 0.02;
  o.sigma_max = 0.01;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("sigma_min"));
  o = s::MaskErrorOptions{};
  o.blobs.max_count = 0;
  CHECK_THROWS(o.check());
  o = s::MaskErrorOptions{};
  o.blobs.size = 0;
  CHECK_THROWS(o.check());
}

TEST_CASE("synth: segmentation-error options are config keys under augment.mask", "[synth]") {
  s::AugmentOptions o;
  mshape::io::load_config(o, "", {"mask.blobs.prob=0.25", "mask.holes.max_count=4"});
  CHECK(o.mask.blobs.prob == 0.25);
  CHECK(o.mask.holes.max_count == 4);
  CHECK(o.mask.holes.size == 0.1);  // the measured defaults of each disc kind
  CHECK(o.mask.blobs.size == 0.08);
  CHECK(o.mask.active());
  CHECK_THROWS_WITH(mshape::io::load_config(o, "", {"mask.holes.prob=2"}),
                    Catch::Contains("mask.holes.prob"));
}
