#include "encoding/proxy.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/torch_api.h"
#include <torch/nn/functional/vision.h>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace mshape::encoding {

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
                 const ProxyEncoding& encoding, const ProxyInputOptions& input) {
  encoding.check();
  input.check();
  MSHAPE_CHECK(crop.resolution == encoding.resolution, "make_proxy: crop resolution ",
               crop.resolution, " != encoding resolution ", encoding.resolution);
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
  const int R = encoding.resolution, ss = encoding.supersample;
  std::vector<uint8_t> sil(size_t(R) * R);
  std::vector<float> cover;
  if (ss == 1) {
    const cv::Mat warped = warp_crop(binary, crop, false);
    for (int r = 0; r < R; ++r) {
      const float* row = warped.ptr<float>(r);
      for (int c = 0; c < R; ++c) sil[size_t(r) * R + c] = row[c] >= 0.5f ? 1 : 0;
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
    cover.resize(size_t(R) * R);
    for (int r = 0; r < R; ++r) {
      const float* row = coverage.ptr<float>(r);
      for (int c = 0; c < R; ++c) {
        cover[size_t(r) * R + c] = row[c];
        sil[size_t(r) * R + c] = row[c] >= 0.5f ? 1 : 0;
      }
    }
  }

  Proxy p;
  p.resolution = R;
  p.crop = crop;
  for (int k = 0; k < kNumJoints; ++k) {
    double u, v;
    crop.apply(joints17x3[3 * k], joints17x3[3 * k + 1], &u, &v);
    const float conf = joints17x3[3 * k + 2];
    bool vis = std::isfinite(u) && std::isfinite(v) && conf >= input.joint_threshold;
    if (vis && input.drop_out_of_frame) vis = u >= 0 && u < R && v >= 0 && v < R;
    p.joints[2 * k] = float(u);
    p.joints[2 * k + 1] = float(v);
    p.confidence[k] = conf;
    p.visible[k] = vis ? 1 : 0;
  }
  ProxyPlanes planes;
  planes.width = planes.height = R;
  planes.silhouette = sil.data();
  planes.coverage = cover.empty() ? nullptr : cover.data();
  planes.joints = p.joints.data();
  planes.visible = p.visible.data();
  p.data.resize(size_t(kNumChannels) * R * R);
  draw_proxy(planes, encoding.heatmap_sigma * R / 256.0, encoding.heatmap_truncate, p.data.data());
  return p;
}

at::Tensor stack_proxies(const std::vector<Proxy>& proxies) {
  MSHAPE_CHECK(!proxies.empty(), "stack_proxies: no proxies");
  const int R = proxies[0].resolution;
  at::Tensor out = torch::empty({int64_t(proxies.size()), kNumChannels, R, R}, torch::kFloat32);
  float* dst = out.data_ptr<float>();
  const size_t n = size_t(kNumChannels) * R * R;
  for (size_t b = 0; b < proxies.size(); ++b) {
    MSHAPE_CHECK(proxies[b].resolution == R && proxies[b].data.size() == n, "stack_proxies: proxy ",
                 b, " has resolution ", proxies[b].resolution, ", not ", R);
    std::memcpy(dst + b * n, proxies[b].data.data(), n * sizeof(float));
  }
  return out;
}

at::Tensor mirror_proxies(const at::Tensor& proxies) {
  TORCH_CHECK(proxies.dim() == 4 && proxies.size(1) == kNumChannels,
              "mirror_proxies: proxies must be [B,", kNumChannels, ",H,W], got ", proxies.sizes());
  std::vector<int64_t> order(kNumChannels);
  order[0] = 0;
  for (int j = 0; j < kNumJoints; ++j) order[1 + j] = 1 + kCocoMirror[j];
  const auto index = torch::tensor(order, torch::TensorOptions().dtype(torch::kLong))
                         .to(proxies.device());
  return proxies.index_select(1, index).flip({3});
}

at::Tensor zoom_proxies(const at::Tensor& proxies, double zoom) {
  TORCH_CHECK(proxies.dim() == 4 && proxies.size(1) == kNumChannels,
              "zoom_proxies: proxies must be [B,", kNumChannels, ",H,W], got ", proxies.sizes());
  TORCH_CHECK(std::isfinite(zoom) && zoom > 0 && zoom <= 8, "zoom_proxies: zoom must be in (0, 8], got ",
              zoom);
  // grid_sample reads output point u' at input point u'/zoom.
  const int64_t B = proxies.size(0);
  auto theta = torch::zeros({B, 2, 3}, proxies.options());
  theta.select(1, 0).select(1, 0).fill_(1.0 / zoom);
  theta.select(1, 1).select(1, 1).fill_(1.0 / zoom);
  namespace F = torch::nn::functional;
  const auto grid = F::affine_grid(theta, proxies.sizes().vec(), /*align_corners=*/false);
  return F::grid_sample(proxies, grid,
                        F::GridSampleFuncOptions()
                            .mode(torch::kBilinear)
                            .padding_mode(torch::kZeros)
                            .align_corners(false));
}

}  // namespace mshape::encoding
