// The built-in pose sampler (synth/pose.h): today's default output pinned,
// the optional families, mirroring and the per-dimension spread floor.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "core/random.h"
#include "synth/pose.h"

namespace s = mshape::synth;

namespace {

// FNV-1a over values rounded to 1e-6 rad: any change of the Rng draws or
// their order moves values by far more, while a last-bit difference of a
// platform's sin/atan2 does not (almost surely) change the hash.
struct Hasher {
  uint64_t h = 1469598103934665603ull;
  void add(double v) {
    const int64_t q = std::llround(v * 1e6);
    for (int b = 0; b < 8; ++b) {
      h ^= uint64_t(q >> (8 * b)) & 0xffu;
      h *= 1099511628211ull;
    }
  }
  std::string hex() const {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    return buf;
  }
};

}  // namespace

TEST_CASE("synth: default pose sampler reproduces the pre-option samples exactly", "[synth]") {
  // Pinned before the optional families, mirroring and the spread floor were
  // added: the committed checkpoint, the synthetic evaluation set and the
  // docs' figures were made from these samples. Update only on purpose.
  s::PoseSampler ps;
  Hasher all, fam;
  float p[s::kPoseDim];
  for (int i = 0; i < 500; ++i) {
    mshape::Rng rng(12345, mshape::stream_id("synth"), uint64_t(i));
    ps.sample(rng, p);
    for (float v : p) all.add(v);
  }
  for (int f = 0; f < 5; ++f)
    for (int i = 0; i < 100; ++i) {
      mshape::Rng rng(uint64_t(f * 1000 + i));
      ps.sample_family(s::PoseFamily(f), rng, p);
      for (float v : p) fam.add(v);
    }
  mshape::Rng rng(7);
  ps.sample(rng, p);
  INFO("first sample: " << p[0] << " " << p[1] << " " << p[2] << " " << p[3] << " " << p[4] << " "
                        << p[5] << " hashes " << all.hex() << " " << fam.hex());
  CHECK(all.hex() == "9ce05e201d9ba747");
  CHECK(fam.hex() == "ed91885fedf08030");
  const double first[6] = {0.247872, -2.04518, 0.155171, -0.0866662, 0.111525, 0.142615};
  for (int k = 0; k < 6; ++k) CHECK(p[k] == Approx(first[k]).margin(2e-6));
}

namespace {

// The options configs/cpu_wild.yaml uses: every family, mirroring, the floor.
s::PoseSamplerOptions wild_options() {
  s::PoseSamplerOptions o;
  o.family_weights = {0.10, 0.10, 0.08, 0.08, 0.06, 0.08, 0.07, 0.05, 0.06, 0.06, 0.07, 0.12, 0.07};
  o.mirror_probability = 0.5;
  o.min_std = 0.06;
  return o;
}

}  // namespace

TEST_CASE("synth: pose sampler options are validated with their key paths", "[synth]") {
  s::PoseSamplerOptions o;
  CHECK_NOTHROW(o.check());
  CHECK_NOTHROW(wild_options().check());
  o.family_weights = {1, 1, 1};
  CHECK_THROWS_WITH(o.check(), Catch::Contains("family_weights") &&
                                   Catch::Contains("expected 13") && Catch::Contains("got 3"));
  o = {};
  o.family_weights[6] = -1;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("family_weights[6] (lunge)"));
  o.family_weights[6] = std::nan("");
  CHECK_THROWS_WITH(o.check(), Catch::Contains("family_weights[6]"));
  o = {};
  for (double& w : o.family_weights) w = 0;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("all weights are zero"));
  o = {};
  o.mirror_probability = 1.5;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("mirror_probability"));
  o = {};
  o.min_std = -0.01;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("min_std"));
  o.min_std = 0.5;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("min_std"));
  CHECK_THROWS(s::PoseSampler(o));
  // Older configs name only the first five families: same samples as the
  // defaults (the new families weigh 0).
  s::PoseSamplerOptions legacy;
  legacy.family_weights = {0.25, 0.25, 0.15, 0.20, 0.15};
  s::PoseSampler a(legacy), b;
  for (int i = 0; i < 200; ++i) {
    mshape::Rng ra{uint64_t(i)}, rb{uint64_t(i)};
    float pa[s::kPoseDim], pb[s::kPoseDim];
    a.sample(ra, pa);
    b.sample(rb, pb);
    for (int k = 0; k < s::kPoseDim; ++k) REQUIRE(pa[k] == pb[k]);
  }
  // A family with weight 0 is never drawn; the others all are.
  s::PoseSampler w(wild_options());
  std::vector<int> count(s::kNumPoseFamilies, 0);
  mshape::Rng rng(3);
  for (int i = 0; i < 5000; ++i) ++count[int(w.sample_family_id(rng))];
  for (int f = 0; f < s::kNumPoseFamilies; ++f) CHECK(count[f] > 100);
  s::PoseSampler d;
  for (int i = 0; i < 2000; ++i) CHECK(int(d.sample_family_id(rng)) < s::kNumLegacyPoseFamilies);
}

TEST_CASE("synth: mirrored pose samples are mirror images", "[synth]") {
  // The mirror draw comes after the body joints, so a sampler that always
  // mirrors sees the same template and jitter as one that never does.
  s::PoseSamplerOptions never = wild_options(), always = wild_options();
  never.mirror_probability = 0.0;
  always.mirror_probability = 1.0;
  s::PoseSampler pn(never), pa(always);
  for (int f = 0; f < s::kNumPoseFamilies; ++f)
    for (int i = 0; i < 50; ++i) {
      double en[s::kSmplJoints][3], ea[s::kSmplJoints][3];
      mshape::Rng r1(uint64_t(100 * f + i)), r2(uint64_t(100 * f + i));
      pn.sample_euler(s::PoseFamily(f), r1, en);
      pa.sample_euler(s::PoseFamily(f), r2, ea);
      for (int j = 1; j < s::kSmplJoints; ++j) {
        const int m = s::mirror_joint(j);
        REQUIRE(ea[j][0] == en[m][0]);
        REQUIRE(ea[j][1] == -en[m][1]);
        REQUIRE(ea[j][2] == -en[m][2]);
      }
      // The axis-angle mirror rule agrees with the Euler one.
      float an[s::kPoseDim] = {}, aa[s::kPoseDim] = {}, mirrored[s::kPoseDim];
      for (int j = 1; j < s::kSmplJoints; ++j) {
        s::euler_xyz_to_axis_angle(en[j][0], en[j][1], en[j][2], an + 3 * j);
        s::euler_xyz_to_axis_angle(ea[j][0], ea[j][1], ea[j][2], aa + 3 * j);
      }
      s::mirror_pose(an, mirrored);
      for (int k = 3; k < s::kPoseDim; ++k) REQUIRE(mirrored[k] == Approx(aa[k]).margin(1e-6));
    }
  // SMPL pairs: L/R hips, knees, ankles, feet, collars, shoulders, elbows,
  // wrists, hands; spine, neck and head are their own partners.
  const int pairs[][2] = {{1, 2},   {4, 5},   {7, 8},   {10, 11}, {13, 14},
                          {16, 17}, {18, 19}, {20, 21}, {22, 23}};
  for (const auto& p : pairs) {
    CHECK(s::mirror_joint(p[0]) == p[1]);
    CHECK(s::mirror_joint(p[1]) == p[0]);
  }
  for (int j : {0, 3, 6, 9, 12, 15}) CHECK(s::mirror_joint(j) == j);
  // p = 0.5: about half the samples are mirrored.
  s::PoseSamplerOptions half = wild_options();
  s::PoseSampler ph(half);
  int mirrored = 0;
  const int n = 4000;
  for (int i = 0; i < n; ++i) {
    double en[s::kSmplJoints][3], eh[s::kSmplJoints][3];
    mshape::Rng r1{uint64_t(i)}, r2{uint64_t(i)};
    pn.sample_euler(s::PoseFamily::kLunge, r1, en);
    ph.sample_euler(s::PoseFamily::kLunge, r2, eh);
    mirrored += eh[s::mirror_joint(1)][0] == en[1][0] && eh[1][0] != en[1][0];
  }
  CHECK(std::abs(mirrored / double(n) - 0.5) < 0.04);
}

TEST_CASE("synth: every pose family stays within the joint limits on 10000 samples", "[synth]") {
  const auto& base = s::joint_limits();
  for (bool wild : {false, true}) {
    s::PoseSamplerOptions o = wild ? wild_options() : s::PoseSamplerOptions{};
    s::PoseSampler ps(o);
    const auto& lim = ps.limits();
    if (!wild) {
      for (int j = 0; j < s::kSmplJoints; ++j)
        for (int k = 0; k < 3; ++k) {
          CHECK(lim[j].lo[k] == base[j].lo[k]);
          CHECK(lim[j].hi[k] == base[j].hi[k]);
        }
    }
    // The floor's widened limits keep the mirror symmetry and contain the
    // anatomical ones.
    for (int j = 1; j < s::kSmplJoints; ++j) {
      const int m = s::mirror_joint(j);
      CHECK(lim[j].lo[0] == Approx(lim[m].lo[0]));
      CHECK(lim[j].lo[1] == Approx(-lim[m].hi[1]));
      CHECK(lim[j].lo[2] == Approx(-lim[m].hi[2]));
      for (int k = 0; k < 3; ++k) {
        CHECK(lim[j].lo[k] <= base[j].lo[k]);
        CHECK(lim[j].hi[k] >= base[j].hi[k]);
        CHECK(lim[j].hi[k] - lim[j].lo[k] >= 5 * o.min_std - 1e-12);
      }
    }
    for (int f = 0; f < s::kNumPoseFamilies; ++f) {
      INFO((wild ? "wild " : "default ") << s::pose_family_name(s::PoseFamily(f)));
      int64_t outside = 0;
      for (int i = 0; i < 10000; ++i) {
        mshape::Rng rng(uint64_t(f), 1, uint64_t(i));
        double e[s::kSmplJoints][3];
        ps.sample_euler(s::PoseFamily(f), rng, e);
        for (int j = 1; j < s::kSmplJoints; ++j)
          for (int k = 0; k < 3; ++k) outside += e[j][k] < lim[j].lo[k] || e[j][k] > lim[j].hi[k];
      }
      CHECK(outside == 0);
    }
  }
}

TEST_CASE("synth: the spread floor holds on every pose dimension", "[synth]") {
  // Std of each axis-angle dimension over 10,000 samples: >= min_std for the
  // mixture of all families and within each family; without the floor the
  // near-deterministic dimensions the floor exists for are there.
  auto stds = [](const s::PoseSampler& ps, int family) {
    std::vector<double> sum(s::kPoseDim, 0.0), sq(s::kPoseDim, 0.0);
    const int n = 10000;
    for (int i = 0; i < n; ++i) {
      mshape::Rng rng(uint64_t(family + 1), 2, uint64_t(i));
      float p[s::kPoseDim];
      if (family < 0)
        ps.sample(rng, p);
      else
        ps.sample_family(s::PoseFamily(family), rng, p);
      for (int k = 0; k < s::kPoseDim; ++k) {
        sum[k] += p[k];
        sq[k] += double(p[k]) * p[k];
      }
    }
    std::vector<double> sd(s::kPoseDim);
    for (int k = 0; k < s::kPoseDim; ++k) {
      const double m = sum[k] / n;
      sd[k] = std::sqrt(std::max(0.0, sq[k] / n - m * m));
    }
    return sd;
  };
  const s::PoseSamplerOptions o = wild_options();
  s::PoseSampler wild(o);
  for (int f = -1; f < s::kNumPoseFamilies; ++f) {
    const auto sd = stds(wild, f);
    for (int k = 3; k < s::kPoseDim; ++k) {
      INFO((f < 0 ? "mixture" : s::pose_family_name(s::PoseFamily(f))) << " dim " << k);
      CHECK(sd[k] >= o.min_std);
    }
  }
  const auto before = stds(s::PoseSampler{}, -1);
  int tiny = 0;
  for (int k = 3; k < s::kPoseDim; ++k) tiny += before[k] < 0.04;
  CHECK(tiny >= 10);
}
