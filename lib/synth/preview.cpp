#include "synth/preview.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "io/image.h"
#include "render/image_io.h"

namespace mshape::synth {

namespace {

// Side of a COCO joint: 0 centre (nose), 1 left, 2 right.
int side_of(int k) { return k == 0 ? 0 : (k % 2 == 1 ? 1 : 2); }

std::array<double, 3> joint_colour(int k) {
  // Left: cyan→blue, right: yellow-orange→red, by joint along the limb.
  const double t = k <= 4 ? 0.0 : (k - 5) / 11.0;
  switch (side_of(k)) {
    case 0:
      return {60, 230, 60};
    case 1:
      return {40 * (1 - t), 220 - 120 * t, 255};
    default:
      return {255, 200 - 150 * t, 40 * (1 - t)};
  }
}

}  // namespace

std::vector<uint8_t> preview_tile(const SampleRecord& rec, int* size_out) {
  const SampleFrame& f = rec.frame;
  const int R = f.width;
  MSHAPE_CHECK(R > 0 && f.height == R && rec.proxy.size() == size_t(18) * R * R,
               "synth::preview_tile: record without a proxy");
  const int up = std::max(1, (256 + R - 1) / R);
  const int S = R * up;
  cv::Mat img(S, S, CV_8UC3, cv::Scalar(0, 0, 0));
  const float* heat = rec.proxy.data() + size_t(R) * R;
  for (int y = 0; y < R; ++y)
    for (int x = 0; x < R; ++x) {
      const size_t i = size_t(y) * R + x;
      double c[3] = {0, 0, 0};
      if (f.silhouette[i]) {
        c[0] = c[1] = c[2] = 120;
      } else if (!rec.clean_silhouette.empty() && rec.clean_silhouette[i]) {
        c[0] = 30;
        c[1] = 30;
        c[2] = 90;  // removed by an occlusion
      }
      for (int k = 0; k < kNumCoco; ++k) {
        const float h = heat[size_t(k) * R * R + i];
        if (h <= 0.01f) continue;
        const auto jc = joint_colour(k);
        for (int ch = 0; ch < 3; ++ch) c[ch] = c[ch] * (1 - h) + jc[ch] * h;
      }
      const cv::Vec3b px(uint8_t(std::clamp(c[0], 0.0, 255.0)),
                         uint8_t(std::clamp(c[1], 0.0, 255.0)),
                         uint8_t(std::clamp(c[2], 0.0, 255.0)));
      for (int dy = 0; dy < up; ++dy)
        for (int dx = 0; dx < up; ++dx) img.at<cv::Vec3b>(y * up + dy, x * up + dx) = px;
    }
  for (const Rect& r : f.occluders) {
    cv::rectangle(img, cv::Point(r.x0 * up, r.y0 * up), cv::Point(r.x1 * up - 1, r.y1 * up - 1),
                  cv::Scalar(240, 220, 0), 1);
  }
  for (int k = 0; k < kNumCoco; ++k) {
    const double u = f.joints[2 * k] * up, v = f.joints[2 * k + 1] * up;
    if (!std::isfinite(u) || !std::isfinite(v)) continue;
    if (u < -10 || v < -10 || u > S + 10 || v > S + 10) continue;
    const auto jc = joint_colour(k);
    const cv::Scalar col(jc[0], jc[1], jc[2]);
    const cv::Point p(int(std::lround(u)), int(std::lround(v)));
    if (f.visible[k]) {
      cv::circle(img, p, 3, cv::Scalar(0, 0, 0), cv::FILLED, cv::LINE_AA);
      cv::circle(img, p, 2, col, cv::FILLED, cv::LINE_AA);
    } else {
      cv::line(img, p + cv::Point(-4, -4), p + cv::Point(4, 4), col, 1, cv::LINE_AA);
      cv::line(img, p + cv::Point(-4, 4), p + cv::Point(4, -4), col, 1, cv::LINE_AA);
    }
  }
  int parts = 0, removed = 0, swapped = 0;
  for (auto x : f.removed_parts) parts += x;
  for (auto x : f.removed_joints) removed += x;
  for (auto x : f.swapped_pairs) swapped += x;
  std::string caption = "#" + std::to_string(rec.index);
  if (rec.crop_mode == 1) caption += " c";
  if (rec.crop_mode == 2) caption += " X";
  bool box = false, half = false;
  for (const Rect& r : f.occluders) {
    const bool is_half =
        (r.x1 - r.x0 == R && r.y1 - r.y0 == R / 2) || (r.y1 - r.y0 == R && r.x1 - r.x0 == R / 2);
    (is_half ? half : box) = true;
  }
  if (box) caption += " B";
  if (half) caption += " H";
  if (parts) caption += " P" + std::to_string(parts);
  if (removed) caption += " R" + std::to_string(removed);
  if (swapped) caption += " S" + std::to_string(swapped);
  cv::putText(img, caption, cv::Point(4, S - 6), cv::FONT_HERSHEY_SIMPLEX, 0.4,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  std::vector<uint8_t> out(size_t(S) * S * 3);
  for (int y = 0; y < S; ++y)
    std::copy(img.ptr<uint8_t>(y), img.ptr<uint8_t>(y) + S * 3, out.data() + size_t(y) * S * 3);
  *size_out = S;
  return out;
}

void write_preview_grid(const std::vector<SampleRecord>& recs, const std::string& path, int cols) {
  MSHAPE_CHECK(!recs.empty(), path, ": no samples to draw");
  std::vector<std::vector<uint8_t>> tiles;
  int S = 0;
  for (const auto& r : recs) tiles.push_back(preview_tile(r, &S));
  int W = 0, H = 0;
  const auto grid = render::tile_grid(tiles, S, S, cols, 4, {255, 255, 255}, &W, &H);
  io::save_png(path, grid.data(), W, H, 3);
}

}  // namespace mshape::synth
