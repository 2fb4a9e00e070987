// Person-box framing of training proxies (synth.framing, issue #14 point 4),
// visibility with self-occlusion (synth.augment.visibility_own_part, point 5),
// and the pin that both options' defaults keep today's generator output.
#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <memory>
#include <string>
#include <vector>

#include "body/body_model.h"
#include "core/error.h"
#include "figure_body.h"
#include "testing/figure_model.h"
#include "synth/generator.h"
#include "synth/pose.h"

namespace s = mshape::synth;
namespace b = mshape::body;

namespace {

using mshape::synth::test::figure_model;

// Poses that do not depend on the built-in sampler (whose families change
// independently of this file): yaw uniform, small Gaussian joint rotations.
class FixedFamilyPoses : public s::PoseSource {
 public:
  void sample(mshape::Rng& rng, float* pose) const override {
    for (int i = 0; i < s::kPoseDim; ++i) pose[i] = float(0.25 * rng.normal());
    pose[0] = 0.f;
    pose[1] = float(rng.uniform(-M_PI, M_PI));
    pose[2] = 0.f;
  }
  std::string describe() const override { return "test poses"; }
};

// One fixed pose: global orientation (axis-angle, body frame) and θ = 0.
class OnePose : public s::PoseSource {
 public:
  explicit OnePose(std::array<float, 3> g) : g_(g) {}
  void sample(mshape::Rng&, float* pose) const override {
    for (int i = 0; i < s::kPoseDim; ++i) pose[i] = 0.f;
    for (int i = 0; i < 3; ++i) pose[i] = g_[i];
  }
  std::string describe() const override { return "one pose"; }

 private:
  std::array<float, 3> g_;
};

// Float sums of a batch, compared with a relative tolerance: the exact bits
// depend on the BLAS / intra-op thread count and on the CPU's kernels (the
// body layer's AVX-512 and AVX2 paths), so a hash of the bytes would pin one machine and
// one OMP_NUM_THREADS; the sums still catch any change of behaviour (a
// different crop, camera, visibility or heatmap moves them by far more).
struct BatchSums {
  double proxy = 0, proxy_sq = 0, silhouette = 0, joints2d = 0, camera = 0, cam_t = 0;
  int64_t visible = 0;
};

BatchSums sums_of(const s::SynthBatch& bt) {
  BatchSums r;
  const at::Tensor p = bt.proxy.to(torch::kFloat64);
  r.proxy = p.sum().item<double>();
  r.proxy_sq = (p * p).sum().item<double>();
  r.silhouette = p.select(1, 0).sum().item<double>();
  r.joints2d = bt.joints2d.to(torch::kFloat64).sum().item<double>();
  r.camera = bt.camera.to(torch::kFloat64).sum().item<double>();
  r.cam_t = bt.cam_t.to(torch::kFloat64).sum().item<double>();
  r.visible = bt.visibility.to(torch::kFloat64).sum().item<double>();
  return r;
}

void check_sums(const BatchSums& got, const BatchSums& want) {
  INFO(std::setprecision(17) << "proxy " << got.proxy << " proxy_sq " << got.proxy_sq
                             << " silhouette " << got.silhouette << " joints2d " << got.joints2d
                             << " camera " << got.camera << " cam_t " << got.cam_t
                             << " visible " << got.visible);
  CHECK(got.proxy == Approx(want.proxy).epsilon(1e-5));
  CHECK(got.proxy_sq == Approx(want.proxy_sq).epsilon(1e-5));
  CHECK(got.silhouette == Approx(want.silhouette).epsilon(1e-5));
  CHECK(got.joints2d == Approx(want.joints2d).epsilon(1e-6).margin(1e-4));
  // The camera is placed from the posed body's extent (float32 skinning):
  // the body layer's AVX2 and AVX-512 kernels round differently (2.6e-9
  // relative measured between them); a different placement moves it by far more.
  CHECK(got.camera == Approx(want.camera).epsilon(1e-6));
  CHECK(got.cam_t == Approx(want.cam_t).epsilon(1e-6));
  CHECK(got.visible == want.visible);
}

}  // namespace

TEST_CASE("synth: default options reproduce the generator's output from before framing",
          "[synth]") {
  // Sums of batches made by the generator before synth.framing and
  // augment.visibility_own_part existed (commit 1fefb80; recorded where the
  // byte hashes of both batches also matched that commit's): the options'
  // defaults must leave the proxies, targets and cameras unchanged (the
  // committed checkpoint and the synthetic evaluation set depend on them).
  s::SynthOptions o;
  o.encoding.resolution = 64;
  o.seed = 11;
  auto poses = std::make_shared<FixedFamilyPoses>();
  s::SynthGenerator gen(o, figure_model(), poses);
  check_sums(sums_of(gen.generate(0, 16, 2)),
             BatchSums{12341.658160412371, 11840.02554044618, 11338, -7.5856051445007324,
                       4405.89630651474, 34.027630573138595, 163});
  o.encoding.supersample = 2;
  o.crop.extreme_crop_prob = 0.4;
  s::SynthGenerator gen2(o, figure_model(), poses);
  check_sums(sums_of(gen2.generate(5, 16, 2)),
             BatchSums{12453.400838903894, 11669.572031878291, 11577.5, -25.790270507335663,
                       5118.4955701828003, 35.395058177411556, 142});
}

TEST_CASE("synth: framing options are range-checked with their key paths", "[synth]") {
  s::SynthOptions o;
  CHECK_FALSE(o.framing.enabled);  // default: today's camera-draw framing
  CHECK(o.framing.bbox_scale == 1.2);
  CHECK(o.framing.scale_jitter == 0.2);
  CHECK(o.framing.centre_jitter == 5.0);
  CHECK_FALSE(o.augment.visibility_own_part);
  o.check();
  auto bad = [](auto edit, const char* key) {
    s::SynthOptions b;
    edit(b);
    CHECK_THROWS_WITH(b.check(), Catch::Matchers::Contains(key));
  };
  bad([](s::SynthOptions& b) { b.framing.bbox_scale = 0.2; }, "bbox_scale: must be");
  bad([](s::SynthOptions& b) { b.framing.scale_jitter = -0.1; }, "scale_jitter: must be");
  bad([](s::SynthOptions& b) { b.framing.scale_jitter = 1.0; }, "scale_jitter: must be");
  bad([](s::SynthOptions& b) { b.framing.centre_jitter = -1; }, "centre_jitter: must be");
  bad([](s::SynthOptions& b) { b.framing.centre_jitter = 100; }, "centre_jitter: must be");
}

namespace {

// Side of the person's box (silhouette pixels and in-image joints) relative
// to the crop, per sample.
double box_fraction(const s::SampleRecord& r) {
  const int R = r.frame.width;
  float kp[51];
  for (int k = 0; k < 17; ++k)
    kp[3 * k] = r.frame.joints[2 * k], kp[3 * k + 1] = r.frame.joints[2 * k + 1], kp[3 * k + 2] = 1;
  mshape::encoding::PersonBox b;
  if (!mshape::encoding::person_box(r.clean_silhouette.data(), R, R, size_t(R), kp, 0.5, &b)) return 0;
  return std::max(b.x1 - b.x0, b.y1 - b.y0) / R;
}

}  // namespace

TEST_CASE("synth: framing puts the person's box x bbox_scale in the crop", "[synth]") {
  s::SynthOptions o = s::clean_options(s::SynthOptions{});
  o.encoding.resolution = 64;
  o.seed = 3;
  o.framing.enabled = true;
  o.framing.scale_jitter = 0;
  o.framing.centre_jitter = 0;
  auto poses = std::make_shared<FixedFamilyPoses>();
  s::SynthGenerator gen(o, figure_model(), poses);
  const auto recs = gen.generate_records(0, 16, 2);
  for (const auto& r : recs) {
    // The box fills 1 / bbox_scale of the crop (to a pixel: the box of the
    // framed render is measured on its own pixel grid) and is centred.
    CHECK(box_fraction(r) == Approx(1 / 1.2).margin(2.5 / 64));
    CHECK(r.framing.resolution == 64);
    CHECK(r.framing.scale != 1.0);
  }
  // Jitter: the box's share of the crop spreads over 1 / (1.2 ± 0.2).
  o.framing.scale_jitter = 0.2;
  o.framing.centre_jitter = 5;
  s::SynthGenerator jit(o, figure_model(), poses);
  double lo = 1, hi = 0;
  for (const auto& r : jit.generate_records(0, 32, 2)) {
    const double f = box_fraction(r);
    lo = std::min(lo, f), hi = std::max(hi, f);
    CHECK(f >= 1 / 1.4 - 2.5 / 64);
    CHECK(f <= 1 / 1.0 + 2.5 / 64);
  }
  CHECK(hi - lo > 0.1);
  // Same bodies and cameras as unframed: framing draws after β, pose and t.
  s::SynthOptions off = o;
  off.framing.enabled = false;
  s::SynthGenerator plain(off, figure_model(), poses);
  const auto a = plain.generate_records(0, 4);
  const auto f = jit.generate_records(0, 4);
  for (int i = 0; i < 4; ++i) {
    CHECK(a[i].pose == f[i].pose);
    CHECK(a[i].cam_t[2] == f[i].cam_t[2]);
    CHECK(a[i].framing.scale == 1.0);
  }
}

TEST_CASE("synth: framed samples with every augmentation do not depend on the thread count",
          "[synth]") {
  s::SynthOptions o;
  o.encoding.resolution = 64;
  o.encoding.supersample = 2;
  o.crop.crop_prob = 0.4;
  o.crop.extreme_crop_prob = 0.3;
  o.framing.enabled = true;
  o.augment.visibility_own_part = true;
  auto poses = std::make_shared<FixedFamilyPoses>();
  s::SynthGenerator gen(o, figure_model(), poses);
  const s::SynthBatch one = gen.generate(0, 12, 1), two = gen.generate(0, 12, 2);
  CHECK(torch::equal(one.proxy, two.proxy));
  CHECK(torch::equal(one.joints2d, two.joints2d));
  CHECK(torch::equal(one.visibility, two.visibility));
  CHECK(torch::equal(one.camera, two.camera));
  CHECK(torch::equal(one.cam_t, two.cam_t));
  CHECK(torch::isfinite(one.proxy).all().item<bool>());
  // The paper's crops still push joints out of the framed image; those are invisible.
  const at::Tensor outside = (one.joints2d.abs() >= 1.0).any(2);
  CHECK(outside.sum().item<int64_t>() > 0);
  CHECK((one.visibility.masked_select(outside) == 0).all().item<bool>());
}

TEST_CASE("synth: self-occlusion visibility hides the far arm in a side view", "[synth]") {
  // T-pose seen from the side (yaw ±π/2): one arm points at the camera, the
  // other away from it behind the torso. The paper's rule counts the far
  // elbow and wrist visible (there is silhouette around them: torso and near
  // arm); the own-part rule does not.
  s::SynthOptions o = s::clean_options(s::SynthOptions{});
  o.encoding.resolution = 128;
  o.camera.t_var = {0, 0, 0};
  for (float yaw : {float(M_PI / 2), float(-M_PI / 2)}) {
    INFO("yaw " << yaw);
    auto poses = std::make_shared<OnePose>(std::array<float, 3>{0.f, yaw, 0.f});
    s::SynthGenerator old_rule(o, figure_model(6890), poses);
    s::SynthOptions n = o;
    n.augment.visibility_own_part = true;
    s::SynthGenerator new_rule(n, figure_model(6890), poses);
    const auto a = old_rule.generate_records(0, 1)[0];
    const auto c = new_rule.generate_records(0, 1)[0];
    // Body frame: the person's left at +x; yaw +π/2 turns +x to -z, i.e.
    // away from the camera (camera z = -body z + t). So yaw +π/2: left arm far.
    const int far_elbow = yaw > 0 ? 7 : 8, far_wrist = yaw > 0 ? 9 : 10;
    const int near_elbow = yaw > 0 ? 8 : 7, near_wrist = yaw > 0 ? 10 : 9;
    CHECK(a.frame.visible[far_elbow] == 1);
    CHECK(a.frame.visible[far_wrist] == 1);
    CHECK(c.frame.visible[far_elbow] == 0);
    CHECK(c.frame.visible[far_wrist] == 0);
    CHECK(c.frame.visible[near_elbow] == 1);
    CHECK(c.frame.visible[near_wrist] == 1);
    CHECK(c.frame.visible[0] == 1);  // the head is its own part
    // Only ω (and the heatmaps of the joints it hides) change.
    CHECK(a.frame.silhouette == c.frame.silhouette);
    CHECK(a.frame.joints == c.frame.joints);
    // The far arm's joints are self-hidden (behind the torso, not an
    // occluder); with self_hidden_input_prob 1 they are drawn into the input,
    // as the front end's detector guesses them, and their targets stay hidden.
    CHECK(c.frame.self_hidden[far_elbow] == 1);
    CHECK(c.frame.self_hidden[far_wrist] == 1);
    CHECK(c.frame.self_hidden[near_elbow] == 0);
    CHECK(c.frame.input_visible[far_elbow] == 0);
    s::SynthOptions d = n;
    d.augment.self_hidden_input_prob = 1;
    s::SynthGenerator drawn(d, figure_model(6890), poses);
    const auto e = drawn.generate_records(0, 1)[0];
    CHECK(e.frame.visible == c.frame.visible);
    CHECK(e.frame.input_visible[far_elbow] == 1);
    CHECK(e.frame.input_visible[far_wrist] == 1);
    for (int k = 0; k < 17; ++k)
      if (!c.frame.self_hidden[k]) CHECK(e.frame.input_visible[k] == c.frame.input_visible[k]);
  }
}

TEST_CASE("synth: self_hidden_input_prob needs the own-part rule", "[synth]") {
  s::AugmentOptions o;
  o.self_hidden_input_prob = 0.5;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("visibility_own_part"));
  o.visibility_own_part = true;
  CHECK_NOTHROW(o.check());
  o.self_hidden_input_prob = 1.5;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("self_hidden_input_prob"));
}

// The figures of docs/synthetic_data.md ("Framing", "Visibility ω"): hidden,
// run with build/bin/tests_synth "[.measure]" (the open body model when
// scripts/setup.sh has built it, else the capsule figure; cpu.yaml's 64²,
// supersample 4, the default sampler and augmentations).
TEST_CASE("synth: measure framing and self-occlusion visibility", "[.measure]") {
  const std::string open =
      std::string(MSHAPE_SOURCE_DIR) + "/data/body_models/open_body_neutral.npz";
  const bool have_open = std::ifstream(open).good();
  const b::BodyModel model = s::load_generator_body_model(have_open ? open : "figure");
  const int n = 512;
  auto stats = [&](s::SynthOptions o, const char* what) {
    o.encoding.resolution = 64;
    o.encoding.supersample = 4;
    s::SynthGenerator old_rule(o, model);
    o.augment.visibility_own_part = true;
    s::SynthGenerator new_rule(o, model);
    const auto a = old_rule.generate_records(0, n, 2);
    const auto c = new_rule.generate_records(0, n, 2);
    int64_t vis_old = 0, vis_new = 0, limbs_old = 0, limbs_new = 0;
    std::vector<double> frac;
    for (int i = 0; i < n; ++i) {
      for (int k = 0; k < 17; ++k) {
        vis_old += a[i].frame.visible[k], vis_new += c[i].frame.visible[k];
        if (k >= 5) limbs_old += a[i].frame.visible[k], limbs_new += c[i].frame.visible[k];
      }
      frac.push_back(box_fraction(a[i]));
    }
    std::sort(frac.begin(), frac.end());
    auto q = [&](double p) { return frac[size_t(p * (n - 1))]; };
    std::printf(
        "%s (%s, %d samples): visible joints old %.3f new %.3f; limb joints (5..16) old "
        "%.3f new %.3f; box side / crop p5 %.3f p25 %.3f p50 %.3f p75 %.3f p95 %.3f, "
        "> 1 (person cut by the crop): %.3f\n",
        what, have_open ? "open body model" : "capsule figure", n, double(vis_old) / (17.0 * n),
        double(vis_new) / (17.0 * n), double(limbs_old) / (12.0 * n),
        double(limbs_new) / (12.0 * n), q(0.05), q(0.25), q(0.5), q(0.75), q(0.95),
        double(std::count_if(frac.begin(), frac.end(), [](double f) { return f >= 0.999; })) / n);
  };
  s::SynthOptions o;
  stats(s::clean_options(o), "clean, camera-draw framing");
  stats(o, "augmented, camera-draw framing");
  o.framing.enabled = true;
  stats(s::clean_options(o), "clean, person-box framing");
  stats(o, "augmented, person-box framing");
}
