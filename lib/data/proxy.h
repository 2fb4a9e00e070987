#pragma once
// Proxy representations from a dataset's own silhouettes and 2D joints (the
// "GT silhouette + 2D joint heatmaps" inputs of the paper's supplementary
// Table 6): crop the square box around the person, resize to the network
// resolution, channel 0 = silhouette (0/1), channels 1..17 = COCO-17 Gaussian
// heatmaps; joints whose confidence is below the threshold (the paper's
// t = 0.025) get an all-zero heatmap. Heatmaps are drawn by
// synth::draw_proxy, the same function that makes the training proxies, so
// evaluation and training inputs agree to the bit in their conventions.
//
// Coordinates: the continuous pixel frame of render/camera.h (pixel (col,row)
// covers [col,col+1) x [row,row+1), centre at +0.5), for the source image and
// for the crop. A square box of side `side` centred at (cx, cy) maps to the
// R x R output by u' = (u - cx) * R / side + R / 2 (same for v).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>
#include <opencv2/core.hpp>

#include "core/options.h"
#include "synth/framing.h"

namespace mshape::data {

struct Ssp3dDataset;
struct Pw3dDataset;

struct ProxyOptions {
  int resolution = 256;            // output H = W, pixels (paper: 256)
  double bbox_scale = 1.2;         // SSP-3D: crop side = bbox_whs * bbox_scale (STRAPS/successor)
  double heatmap_sigma = 4.0;      // pixels at 256², scaled by resolution / 256
  double heatmap_truncate = 4.0;   // heatmaps are zero beyond this many sigma (as synth)
  double joint_threshold = 0.025;  // confidence below this: joint dropped (paper, t = 0.025)
  bool drop_out_of_frame = true;   // joints outside the crop are dropped (training's rule (1))
  // As synth.supersample (use the model's value): > 1 makes channel 0 the
  // covered fraction of each pixel, from a 0/1 crop at supersample x the
  // resolution, area-averaged; 1 = a 0/1 silhouette.
  int supersample = 1;
  void visit(OptionsVisitor& v) {
    v.field("resolution", resolution);
    v.field("bbox_scale", bbox_scale);
    v.field("heatmap_sigma", heatmap_sigma);
    v.field("heatmap_truncate", heatmap_truncate);
    v.field("joint_threshold", joint_threshold);
    v.field("drop_out_of_frame", drop_out_of_frame);
    v.field("supersample", supersample);
  }
  void check() const;
};

// The crop transform and the square box, shared with the training generator's
// framing (synth/framing.h, the rule's single home; re-exported here under
// their old names).
using synth::CropTransform;
using synth::square_crop;

// Resamples `image` (CV_8UC1, CV_8UC3 or CV_32FC1) through `crop` into a
// resolution x resolution image of the same type; bilinear (or nearest),
// zero outside the source.
cv::Mat warp_crop(const cv::Mat& image, const CropTransform& crop, bool nearest = false);

struct Proxy {
  int resolution = 0;
  std::vector<float> data;             // [18,R,R] float32: silhouette, 17 heatmaps
  std::array<float, 17 * 2> joints{};  // joint (u, v) in crop pixels (all 17, drawn or not)
  std::array<float, 17> confidence{};  // as given
  std::array<uint8_t, 17> visible{};   // 1 = drawn into its heatmap
  CropTransform crop;
};

// silhouette: [H,W] CV_8UC1 or CV_8UC3 (first channel used); pixels count as
// person when > half the image's maximum (works for 0/1 and 0/255 masks).
// joints17x3: [17,3] (x, y, confidence) in source pixels, COCO-17 order.
Proxy make_proxy(const cv::Mat& silhouette, const float* joints17x3, const CropTransform& crop,
                 const ProxyOptions& options);

// SSP-3D row i: crop centred at bbox_centres[i] (stored (row, col)) with side
// bbox_whs[i] * bbox_scale.
CropTransform ssp3d_crop(const Ssp3dDataset& d, int64_t i, const ProxyOptions& options);
// Loads silhouettes/<fname> and builds the proxy of row i from it and joints2D[i].
Proxy ssp3d_proxy(const Ssp3dDataset& d, int64_t i, const ProxyOptions& options);

// 3DPW row i: crop centred at center[i] (x, y) with side box_size[i] (SPIN's
// 1.2 margin is already in its scale, so bbox_scale is not applied).
CropTransform pw3d_crop(const Pw3dDataset& d, int64_t i, const ProxyOptions& options);

// [B,18,R,R] float32 CPU tensor from proxies of one resolution.
at::Tensor stack_proxies(const std::vector<Proxy>& proxies);

}  // namespace mshape::data
