#include "data/proxy.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <torch/torch.h>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "data/pw3d.h"
#include "data/ssp3d.h"
#include "io/image.h"
#include "synth/augment.h"

namespace mshape::data {

void ProxyOptions::check() const {
  MSHAPE_CHECK(resolution >= 8 && resolution <= 4096, "proxy: resolution: expected 8..4096, got ",
               resolution);
  MSHAPE_CHECK(bbox_scale > 0, "proxy: bbox_scale: must be > 0, got ", bbox_scale);
  MSHAPE_CHECK(heatmap_sigma > 0, "proxy: heatmap_sigma: must be > 0, got ", heatmap_sigma);
  MSHAPE_CHECK(heatmap_truncate > 0, "proxy: heatmap_truncate: must be > 0, got ",
               heatmap_truncate);
  MSHAPE_CHECK(joint_threshold >= 0 && joint_threshold <= 1,
               "proxy: joint_threshold: expected 0..1, got ", joint_threshold);
  MSHAPE_CHECK(supersample >= 1 && supersample <= 8, "proxy: supersample: expected 1..8, got ",
               supersample);
}

cv::Mat warp_crop(const cv::Mat& image, const CropTransform& crop, bool nearest) {
  MSHAPE_CHECK(!image.empty(), "warp_crop: empty image");
  MSHAPE_CHECK(image.type() == CV_8UC1 || image.type() == CV_8UC3 || image.type() == CV_32FC1,
               "warp_crop: expected CV_8UC1, CV_8UC3 or CV_32FC1");
  // OpenCV puts pixel centres at integers (p = u - 0.5): p' = s p + (o + s/2 - 1/2).
  cv::Mat m = (cv::Mat_<double>(2, 3) << crop.scale, 0.0, crop.offset_x + 0.5 * crop.scale - 0.5,
               0.0, crop.scale, crop.offset_y + 0.5 * crop.scale - 0.5);
  cv::Mat out;
  cv::warpAffine(image, out, m, cv::Size(crop.resolution, crop.resolution),
                 nearest ? cv::INTER_NEAREST : cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                 cv::Scalar::all(0));
  return out;
}

Proxy make_proxy(const cv::Mat& silhouette, const float* joints17x3, const CropTransform& crop,
                 const ProxyOptions& options) {
  options.check();
  MSHAPE_CHECK(crop.resolution == options.resolution, "make_proxy: crop resolution ",
               crop.resolution, " != options.resolution ", options.resolution);
  MSHAPE_CHECK(!silhouette.empty(), "make_proxy: empty silhouette");
  MSHAPE_CHECK(
      silhouette.depth() == CV_8U && (silhouette.channels() == 1 || silhouette.channels() == 3),
      "make_proxy: silhouette must be CV_8UC1 or CV_8UC3");
  cv::Mat mask;
  if (silhouette.channels() == 1) {
    mask = silhouette;
  } else {
    cv::extractChannel(silhouette, mask, 0);
  }
  double maxv = 0;
  cv::minMaxLoc(mask, nullptr, &maxv);
  // 0/1 float mask, bilinear resampling, then 0.5 threshold: the crop's
  // silhouette edge lands where the source's does, at any scale.
  cv::Mat binary;
  if (maxv > 0) {
    cv::compare(mask, maxv * 0.5, binary, cv::CMP_GT);
    binary.convertTo(binary, CV_32F, 1.0 / 255.0);
  } else {
    binary = cv::Mat::zeros(mask.size(), CV_32F);
  }
  const int R = options.resolution, ss = options.supersample;
  synth::SampleFrame frame;
  frame.width = frame.height = R;
  frame.silhouette.resize(size_t(R) * R);
  if (ss == 1) {
    const cv::Mat warped = warp_crop(binary, crop, false);
    for (int r = 0; r < R; ++r) {
      const float* row = warped.ptr<float>(r);
      for (int c = 0; c < R; ++c) frame.silhouette[size_t(r) * R + c] = row[c] >= 0.5f ? 1 : 0;
    }
  } else {
    // The synthetic generator's soft silhouette (synth.supersample): a 0/1
    // crop on a grid ss times finer, then the covered fraction per pixel.
    CropTransform fine = crop;
    fine.scale *= ss;
    fine.offset_x *= ss;
    fine.offset_y *= ss;
    fine.resolution = R * ss;
    cv::Mat fine_mask = warp_crop(binary, fine, false);
    cv::threshold(fine_mask, fine_mask, 0.5, 1.0, cv::THRESH_BINARY);
    cv::Mat coverage;
    cv::resize(fine_mask, coverage, cv::Size(R, R), 0, 0, cv::INTER_AREA);
    frame.coverage.resize(size_t(R) * R);
    for (int r = 0; r < R; ++r) {
      const float* row = coverage.ptr<float>(r);
      for (int c = 0; c < R; ++c) {
        frame.coverage[size_t(r) * R + c] = row[c];
        frame.silhouette[size_t(r) * R + c] = row[c] >= 0.5f ? 1 : 0;
      }
    }
  }

  Proxy p;
  p.resolution = R;
  p.crop = crop;
  for (int k = 0; k < kNumCoco; ++k) {
    double u, v;
    crop.apply(joints17x3[3 * k], joints17x3[3 * k + 1], &u, &v);
    const float conf = joints17x3[3 * k + 2];
    bool vis = std::isfinite(u) && std::isfinite(v) && conf >= options.joint_threshold;
    if (vis && options.drop_out_of_frame) vis = u >= 0 && u < R && v >= 0 && v < R;
    p.joints[2 * k] = float(u);
    p.joints[2 * k + 1] = float(v);
    p.confidence[k] = conf;
    p.visible[k] = vis ? 1 : 0;
    frame.input_joints[2 * k] = float(u);
    frame.input_joints[2 * k + 1] = float(v);
    frame.input_visible[k] = p.visible[k];
  }
  frame.joints = frame.input_joints;
  frame.visible = frame.input_visible;
  p.data.resize(size_t(1 + kNumCoco) * R * R);
  synth::draw_proxy(frame, options.heatmap_sigma * R / 256.0, options.heatmap_truncate,
                    p.data.data());
  return p;
}

CropTransform ssp3d_crop(const Ssp3dDataset& d, int64_t i, const ProxyOptions& options) {
  MSHAPE_CHECK(i >= 0 && i < d.size(), "ssp3d_crop: row ", i, " out of range [0,", d.size(), ")");
  const float* c = d.bbox_centres.data_ptr<float>() + 2 * i;
  const double side = double(d.bbox_whs.data_ptr<float>()[i]) * options.bbox_scale;
  // Stored as (row, col) = (y, x).
  return square_crop(c[1], c[0], side, options.resolution);
}

Proxy ssp3d_proxy(const Ssp3dDataset& d, int64_t i, const ProxyOptions& options) {
  const CropTransform crop = ssp3d_crop(d, i, options);
  const cv::Mat sil = io::load_image_rgb(d.silhouette_path(i));
  return make_proxy(sil, d.joints2d.data_ptr<float>() + i * kNumCoco * 3, crop, options);
}

CropTransform pw3d_crop(const Pw3dDataset& d, int64_t i, const ProxyOptions& options) {
  MSHAPE_CHECK(i >= 0 && i < d.size(), "pw3d_crop: row ", i, " out of range [0,", d.size(), ")");
  const float* c = d.center.data_ptr<float>() + 2 * i;
  return square_crop(c[0], c[1], d.box_size.data_ptr<float>()[i], options.resolution);
}

at::Tensor stack_proxies(const std::vector<Proxy>& proxies) {
  MSHAPE_CHECK(!proxies.empty(), "stack_proxies: no proxies");
  const int R = proxies[0].resolution;
  at::Tensor out = torch::empty({int64_t(proxies.size()), 1 + kNumCoco, R, R}, torch::kFloat32);
  float* dst = out.data_ptr<float>();
  const size_t n = size_t(1 + kNumCoco) * R * R;
  for (size_t b = 0; b < proxies.size(); ++b) {
    MSHAPE_CHECK(proxies[b].resolution == R && proxies[b].data.size() == n, "stack_proxies: proxy ",
                 b, " has resolution ", proxies[b].resolution, ", not ", R);
    std::memcpy(dst + b * n, proxies[b].data.data(), n * sizeof(float));
  }
  return out;
}

}  // namespace mshape::data
