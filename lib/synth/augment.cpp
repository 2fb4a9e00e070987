#include "synth/augment.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace mshape::synth {

namespace {

void check_prob(double p, const char* key) {
  MSHAPE_CHECK(p >= 0.0 && p <= 1.0, key, ": probability must be in [0,1], got ", p);
}

}  // namespace

void MaskDiscOptions::visit(OptionsVisitor& v) {
  v.field("prob", prob);
  v.field("max_count", max_count);
  v.field("size", size);
}

void MaskDiscOptions::check() const {
  check_prob(prob, "prob");
  MSHAPE_CHECK(max_count >= 1, "max_count: must be >= 1, got ", max_count);
  MSHAPE_CHECK(size > 0 && size <= 0.5,
               "size: must be in (0,0.5] (a fraction of the person's height), got ", size);
}

void MaskErrorOptions::visit(OptionsVisitor& v) {
  v.field("boundary_prob", boundary_prob);
  v.field("sigma_min", sigma_min);
  v.field("sigma_max", sigma_max);
  v.field("threshold_min", threshold_min);
  v.field("threshold_max", threshold_max);
  v.field("threshold_noise", threshold_noise);
  v.field("holes", holes);
  v.field("blobs", blobs);
}

// Direct calls (SynthOptions::check) check the discs here; a config reader
// checks them again under their own key path (holes.prob, ...).
void MaskErrorOptions::check() const {
  check_prob(boundary_prob, "boundary_prob");
  MSHAPE_CHECK(sigma_min >= 0 && sigma_min <= sigma_max && sigma_max <= 0.2,
               "sigma_min, sigma_max: need 0 <= min <= max <= 0.2 (fractions of the person's "
               "height), got ",
               sigma_min, ", ", sigma_max);
  MSHAPE_CHECK(threshold_min > 0 && threshold_min <= threshold_max && threshold_max < 1,
               "threshold_min, threshold_max: need 0 < min <= max < 1, got ", threshold_min, ", ",
               threshold_max);
  MSHAPE_CHECK(threshold_noise >= 0 && threshold_noise <= 0.5,
               "threshold_noise: must be in [0,0.5], got ", threshold_noise);
  holes.check();
  blobs.check();
}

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
  v.field("self_hidden_input_prob", self_hidden_input_prob);
  v.field("mask", mask);
}

void AugmentOptions::check() const {
  check_prob(part_occlusion_prob, "part_occlusion_prob");
  check_prob(occlusion_box_prob, "occlusion_box_prob");
  check_prob(half_image_prob, "half_image_prob");
  check_prob(joint_removal_prob, "joint_removal_prob");
  check_prob(lr_swap_prob, "lr_swap_prob");
  MSHAPE_CHECK(occlusion_box_size > 0, "occlusion_box_size: must be > 0, got ", occlusion_box_size);
  MSHAPE_CHECK(joint_noise >= 0, "joint_noise: must be >= 0, got ", joint_noise);
  MSHAPE_CHECK(visibility_radius >= 0, "visibility_radius: must be >= 0");
  MSHAPE_CHECK(visibility_min_pixels >= 0, "visibility_min_pixels: must be >= 0");
  check_prob(self_hidden_input_prob, "self_hidden_input_prob");
  MSHAPE_CHECK(self_hidden_input_prob == 0 || visibility_own_part,
               "self_hidden_input_prob: needs visibility_own_part (no joint is self-hidden "
               "under the paper's rule), got ",
               self_hidden_input_prob);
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
    bool self_hidden = false;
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
        int any = 0;
        for (int y = std::max(0, row - r); y <= std::min(s.height - 1, row + r); ++y) {
          const uint8_t* line = &s.silhouette[size_t(y) * s.width];
          const int32_t* parts = &s.parts[size_t(y) * s.width];
          for (int x = std::max(0, col - r); x <= std::min(s.width - 1, col + r); ++x) {
            const int32_t l = parts[x];
            any += line[x];
            count += line[x] && l >= 0 && (l == own[0] || l == own[1] || l == own[2]);
          }
        }
        self_hidden = any >= min_px && count < min_px;
      }
      vis = count >= min_px;
    }
    s.visible[k] = vis ? 1 : 0;
    s.self_hidden[k] = self_hidden ? 1 : 0;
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

void draw_self_hidden(SampleFrame& s, double prob, Rng& rng) {
  if (prob <= 0) return;
  for (int k = 0; k < kNumCoco; ++k) {
    const bool draw = rng.bernoulli(prob);
    if (draw && s.self_hidden[k] && !s.removed_joints[k]) s.input_visible[k] = 1;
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

int silhouette_height(const SampleFrame& s) {
  int top = -1, bottom = -1;
  for (int y = 0; y < s.height; ++y) {
    const uint8_t* line = &s.silhouette[size_t(y) * s.width];
    if (std::any_of(line, line + s.width, [](uint8_t v) { return v != 0; })) {
      if (top < 0) top = y;
      bottom = y;
    }
  }
  return top < 0 ? 0 : bottom - top + 1;
}

namespace {

// Centres for discs: a uniform pick among `candidates` (pixels packed as
// (y << 16) | x; none: (-1, -1)). One randint per call whatever they hold.
cv::Point random_pixel(const std::vector<int>& candidates, Rng& rng) {
  const int64_t i = rng.randint(0, 1 << 30);
  if (candidates.empty()) return {-1, -1};
  const int idx = candidates[size_t(i % int64_t(candidates.size()))];
  return {idx % (1 << 16), idx >> 16};
}

std::vector<int> silhouette_pixels(const cv::Mat& soft, bool boundary_only) {
  std::vector<int> out;
  for (int y = 0; y < soft.rows; ++y)
    for (int x = 0; x < soft.cols; ++x) {
      if (soft.at<float>(y, x) < 0.5f) continue;
      if (boundary_only) {
        auto bg = [&](int yy, int xx) {
          return yy < 0 || xx < 0 || yy >= soft.rows || xx >= soft.cols ||
                 soft.at<float>(yy, xx) < 0.5f;
        };
        if (!(bg(y - 1, x) || bg(y + 1, x) || bg(y, x - 1) || bg(y, x + 1))) continue;
      }
      out.push_back((y << 16) | x);
    }
  return out;
}

}  // namespace

void mask_errors(SampleFrame& s, const MaskErrorOptions& o, double h, Rng& rng) {
  if (!o.active()) return;
  const bool boundary = rng.bernoulli(o.boundary_prob);
  const bool holes = rng.bernoulli(o.holes.prob);
  const bool blobs = rng.bernoulli(o.blobs.prob);
  if ((!boundary && !holes && !blobs) || h <= 0) return;
  // The soft mask the segmenter would threshold: the supersampled coverage
  // when there is one (its 0.5 contour is the silhouette's), else the 0/1 mask.
  cv::Mat soft(s.height, s.width, CV_32FC1);
  for (size_t i = 0; i < s.silhouette.size(); ++i)
    soft.at<float>(int(i)) = s.coverage.empty() ? float(s.silhouette[i]) : s.coverage[i];
  if (boundary) {
    const double sigma = rng.uniform(o.sigma_min, o.sigma_max) * h;
    const double tau = rng.uniform(o.threshold_min, o.threshold_max);
    // A segmenter's probability map is the person blurred by its receptive
    // field; thresholding it away from 0.5 moves the edge by ~σ·Φ⁻¹(1-τ) and
    // erodes or fills details narrower than σ. The remap keeps the result
    // soft, with τ sent to 0.5 (the silhouette's contour).
    if (sigma >= 0.25) {
      cv::GaussianBlur(soft, soft, cv::Size(0, 0), sigma, sigma, cv::BORDER_CONSTANT);
    }
    cv::Mat taus(soft.size(), CV_32FC1, cv::Scalar(tau));
    if (o.threshold_noise > 0) {
      cv::Mat field(soft.size(), CV_32FC1);
      for (int i = 0; i < field.rows * field.cols; ++i) field.at<float>(i) = float(rng.normal());
      const double corr = std::max(0.5, 0.03 * h);
      cv::GaussianBlur(field, field, cv::Size(0, 0), corr, corr, cv::BORDER_REFLECT);
      cv::Scalar mean, stddev;
      cv::meanStdDev(field, mean, stddev);
      if (stddev[0] > 0) taus += (field - mean[0]) * (o.threshold_noise / stddev[0]);
      cv::min(cv::max(taus, 0.05), 0.95, taus);
    }
    for (int i = 0; i < soft.rows * soft.cols; ++i) {
      float& b = soft.at<float>(i);
      const float t = taus.at<float>(i);
      b = b < t ? 0.5f * b / t : 0.5f + 0.5f * (b - t) / (1 - t);
    }
  }
  auto discs = [&](const MaskDiscOptions& d, float value, bool boundary_only) {
    const int n = int(rng.randint(1, int64_t(d.max_count) + 1));
    const std::vector<int> candidates = silhouette_pixels(soft, boundary_only);
    for (int k = 0; k < n; ++k) {
      const cv::Point c = random_pixel(candidates, rng);
      const double radius = rng.uniform(0.5, 1.0) * d.size * h;
      if (c.x < 0 || h <= 0) continue;
      cv::circle(soft, c, std::max(1, int(std::lround(radius))), cv::Scalar(value), cv::FILLED);
    }
  };
  if (holes) discs(o.holes, 0.f, false);
  if (blobs) discs(o.blobs, 1.f, true);
  for (size_t i = 0; i < s.silhouette.size(); ++i) {
    const float c = std::clamp(soft.at<float>(int(i)), 0.f, 1.f);
    s.silhouette[i] = c >= 0.5f ? 1 : 0;
    if (!s.coverage.empty()) s.coverage[i] = c;
  }
}

void augment(SampleFrame& s, const AugmentOptions& o, Rng& rng) {
  const int person_height = o.mask.active() ? silhouette_height(s) : 0;
  occlude_parts(s, o.part_occlusion_prob, rng);
  occlusion_box(s, o.occlusion_box_prob, o.occlusion_box_size, rng);
  half_image_occlusion(s, o.half_image_prob, rng);
  compute_visibility(s, o.visibility_radius, o.visibility_min_pixels, o.visibility_own_part);
  remove_joints(s, o.joint_removal_prob, rng);
  draw_self_hidden(s, o.self_hidden_input_prob, rng);
  joint_noise(s, o.joint_noise, rng);
  lr_swap(s, o.lr_swap_prob, rng);
  mask_errors(s, o.mask, person_height, rng);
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
