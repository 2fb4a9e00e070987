#include "synth/augment.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"

namespace mshape::synth {

namespace {

void check_prob(double p, const char* key) {
  MSHAPE_CHECK(p >= 0.0 && p <= 1.0, key, ": probability must be in [0,1], got ", p);
}

}  // namespace

void AugmentOptions::visit(OptionsVisitor& v) {
  v.field("part_occlusion_prob", part_occlusion_prob);
  v.field("occlusion_box_prob", occlusion_box_prob);
  v.field("occlusion_box_size", occlusion_box_size);
  v.field("half_image_prob", half_image_prob);
  v.field("joint_removal_prob", joint_removal_prob);
  v.field("joint_noise", joint_noise);
  v.field("lr_swap_prob", lr_swap_prob);
  v.field("visibility_radius", visibility_radius);
  v.field("visibility_min_pixels", visibility_min_pixels);
  v.field("visibility_own_part", visibility_own_part);
}

void AugmentOptions::check() const {
  check_prob(part_occlusion_prob, "part_occlusion_prob");
  check_prob(occlusion_box_prob, "occlusion_box_prob");
  check_prob(half_image_prob, "half_image_prob");
  check_prob(joint_removal_prob, "joint_removal_prob");
  check_prob(lr_swap_prob, "lr_swap_prob");
  MSHAPE_CHECK(occlusion_box_size > 0, "occlusion_box_size: must be > 0, got ",
               occlusion_box_size);
  MSHAPE_CHECK(joint_noise >= 0, "joint_noise: must be >= 0, got ", joint_noise);
  MSHAPE_CHECK(visibility_radius >= 0, "visibility_radius: must be >= 0");
  MSHAPE_CHECK(visibility_min_pixels >= 0, "visibility_min_pixels: must be >= 0");
}

void occlude_parts(SampleFrame& s, double prob, Rng& rng) {
  bool any = false;
  for (int p = 0; p < kNumParts; ++p) {
    s.removed_parts[p] = rng.bernoulli(prob) ? 1 : 0;
    any |= s.removed_parts[p] != 0;
  }
  if (!any) return;
  for (size_t i = 0; i < s.parts.size(); ++i) {
    const int32_t l = s.parts[i];
    if (l >= 0 && l < kNumParts && s.removed_parts[l]) {
      s.silhouette[i] = 0;
      if (!s.coverage.empty()) s.coverage[i] = 0.f;
      s.parts[i] = -1;
    }
  }
}

void apply_occluder(SampleFrame& s, const Rect& r0) {
  Rect r = r0;
  r.x0 = std::clamp(r.x0, 0, s.width);
  r.x1 = std::clamp(r.x1, 0, s.width);
  r.y0 = std::clamp(r.y0, 0, s.height);
  r.y1 = std::clamp(r.y1, 0, s.height);
  if (r.x0 >= r.x1 || r.y0 >= r.y1) return;
  for (int y = r.y0; y < r.y1; ++y) {
    std::memset(&s.silhouette[size_t(y) * s.width + r.x0], 0, size_t(r.x1 - r.x0));
    if (!s.coverage.empty()) {
      std::fill(&s.coverage[size_t(y) * s.width + r.x0], &s.coverage[size_t(y) * s.width + r.x1],
                0.f);
    }
    std::fill(&s.parts[size_t(y) * s.width + r.x0], &s.parts[size_t(y) * s.width + r.x1], -1);
  }
  s.occluders.push_back(r);
}

void occlusion_box(SampleFrame& s, double prob, double size256, Rng& rng) {
  if (!rng.bernoulli(prob)) return;
  // Silhouette bounding box, so that the box usually lands on the body.
  int x0 = s.width, y0 = s.height, x1 = -1, y1 = -1;
  for (int y = 0; y < s.height; ++y) {
    const uint8_t* row = &s.silhouette[size_t(y) * s.width];
    for (int x = 0; x < s.width; ++x) {
      if (row[x]) {
        x0 = std::min(x0, x);
        x1 = std::max(x1, x);
        y0 = std::min(y0, y);
        y1 = std::max(y1, y);
      }
    }
  }
  if (x1 < 0) {
    x0 = 0;
    y0 = 0;
    x1 = s.width - 1;
    y1 = s.height - 1;
  }
  const double cx = rng.uniform(x0, x1 + 1.0), cy = rng.uniform(y0, y1 + 1.0);
  const double side = size256 * s.scale();
  Rect r;
  r.x0 = int(std::lround(cx - 0.5 * side));
  r.y0 = int(std::lround(cy - 0.5 * side));
  r.x1 = r.x0 + int(std::lround(side));
  r.y1 = r.y0 + int(std::lround(side));
  apply_occluder(s, r);
}

void half_image_occlusion(SampleFrame& s, double prob, Rng& rng) {
  if (!rng.bernoulli(prob)) return;
  const int which = int(rng.randint(0, 4));  // 0 top, 1 bottom, 2 left, 3 right
  Rect r{0, 0, s.width, s.height};
  if (which == 0) r.y1 = s.height / 2;
  if (which == 1) r.y0 = s.height / 2;
  if (which == 2) r.x1 = s.width / 2;
  if (which == 3) r.x0 = s.width / 2;
  apply_occluder(s, r);
}

void compute_visibility(SampleFrame& s, int radius256, double min_pixels256, bool own_part) {
  MSHAPE_CHECK(!own_part || s.parts.size() == s.silhouette.size(),
               "synth: the self-occlusion visibility rule needs the part map (", s.parts.size(),
               " labels for ", s.silhouette.size(), " pixels)");
  const double sc = s.scale();
  const int r = int(std::lround(radius256 * sc));
  const double min_px = min_pixels256 * sc * sc;
  for (int k = 0; k < kNumCoco; ++k) {
    const double u = s.joints[2 * k], v = s.joints[2 * k + 1];
    bool vis =
        std::isfinite(u) && std::isfinite(v) && u >= 0 && u < s.width && v >= 0 && v < s.height;
    if (vis) {
      for (const Rect& o : s.occluders) vis = vis && !o.contains(u, v);
    }
    if (vis) {
      const int col = int(std::floor(u)), row = int(std::floor(v));
      int count = 0;
      if (!own_part) {
        for (int y = std::max(0, row - r); y <= std::min(s.height - 1, row + r); ++y) {
          const uint8_t* line = &s.silhouette[size_t(y) * s.width];
          for (int x = std::max(0, col - r); x <= std::min(s.width - 1, col + r); ++x)
            count += line[x];
        }
      } else {
        // Self-occlusion: only pixels where the joint's own limb is the
        // front-most surface (the render's part labels) show the joint; the
        // paper's rule counts a hidden elbow behind the torso as visible.
        const auto& own = kCocoJointParts[k];
        for (int y = std::max(0, row - r); y <= std::min(s.height - 1, row + r); ++y) {
          const uint8_t* line = &s.silhouette[size_t(y) * s.width];
          const int32_t* parts = &s.parts[size_t(y) * s.width];
          for (int x = std::max(0, col - r); x <= std::min(s.width - 1, col + r); ++x) {
            const int32_t l = parts[x];
            count += line[x] && l >= 0 && (l == own[0] || l == own[1] || l == own[2]);
          }
        }
      }
      vis = count >= min_px;
    }
    s.visible[k] = vis ? 1 : 0;
  }
  s.input_joints = s.joints;
  s.input_visible = s.visible;
}

void remove_joints(SampleFrame& s, double prob, Rng& rng) {
  for (int k = 0; k < kNumCoco; ++k) {
    s.removed_joints[k] = rng.bernoulli(prob) ? 1 : 0;
    if (s.removed_joints[k]) {
      s.visible[k] = 0;
      s.input_visible[k] = 0;
    }
  }
}

void joint_noise(SampleFrame& s, double amplitude256, Rng& rng) {
  const double a = amplitude256 * s.scale();
  for (int k = 0; k < 2 * kNumCoco; ++k) {
    const double n = rng.uniform(-1.0, 1.0);  // always drawn: stream independent of a
    s.input_joints[k] = float(s.input_joints[k] + a * n);
  }
}

void lr_swap(SampleFrame& s, double prob, Rng& rng) {
  for (size_t p = 0; p < kLrSwapPairs.size(); ++p) {
    s.swapped_pairs[p] = rng.bernoulli(prob) ? 1 : 0;
    if (!s.swapped_pairs[p]) continue;
    const int a = kLrSwapPairs[p][0], b = kLrSwapPairs[p][1];
    std::swap(s.input_joints[2 * a], s.input_joints[2 * b]);
    std::swap(s.input_joints[2 * a + 1], s.input_joints[2 * b + 1]);
    std::swap(s.input_visible[a], s.input_visible[b]);
  }
}

void augment(SampleFrame& s, const AugmentOptions& o, Rng& rng) {
  occlude_parts(s, o.part_occlusion_prob, rng);
  occlusion_box(s, o.occlusion_box_prob, o.occlusion_box_size, rng);
  half_image_occlusion(s, o.half_image_prob, rng);
  compute_visibility(s, o.visibility_radius, o.visibility_min_pixels, o.visibility_own_part);
  remove_joints(s, o.joint_removal_prob, rng);
  joint_noise(s, o.joint_noise, rng);
  lr_swap(s, o.lr_swap_prob, rng);
}

encoding::ProxyPlanes proxy_planes(const SampleFrame& s) {
  const size_t plane = size_t(s.width) * s.height;
  MSHAPE_CHECK(s.silhouette.size() == plane, "synth: silhouette has ", s.silhouette.size(),
               " pixels, expected ", plane);
  MSHAPE_CHECK(s.coverage.empty() || s.coverage.size() == plane, "synth: coverage has ",
               s.coverage.size(), " pixels, expected ", plane);
  encoding::ProxyPlanes p;
  p.width = s.width;
  p.height = s.height;
  p.silhouette = s.silhouette.data();
  p.coverage = s.coverage.empty() ? nullptr : s.coverage.data();
  p.joints = s.input_joints.data();
  p.visible = s.input_visible.data();
  return p;
}

}  // namespace mshape::synth
