#pragma once
// Proxies from images: an input's own silhouette and 2D joints cropped and
// drawn in the network's encoding (encoding/encoding.h: the layout, the
// parameters and the drawing; encoding/framing.h: the crop), and batches of
// them for the network.
//
// Coordinates: the continuous pixel frame of render/camera.h (pixel (col,row)
// covers [col,col+1) x [row,row+1), centre at +0.5), for the source image and
// for the crop.

#include <array>
#include <cstdint>
#include <vector>

#include <ATen/core/Tensor.h>
#include <opencv2/core.hpp>

#include "encoding/encoding.h"
#include "encoding/framing.h"

namespace mshape::encoding {

// Resamples `image` (CV_8UC1, CV_8UC3 or CV_32FC1) through `crop` into a
// resolution x resolution image of the same type; bilinear (or nearest),
// zero outside the source.
cv::Mat warp_crop(const cv::Mat& image, const CropTransform& crop, bool nearest = false);

struct Proxy {
  int resolution = 0;
  std::vector<float> data;                     // [18,R,R] float32: silhouette, 17 heatmaps
  std::array<float, kNumJoints * 2> joints{};  // joint (u, v) in crop pixels (all 17, drawn or not)
  std::array<float, kNumJoints> confidence{};  // as given
  std::array<uint8_t, kNumJoints> visible{};   // 1 = drawn into its heatmap
  CropTransform crop;
};

// A proxy from an input's own silhouette and 2D joints (the "GT silhouette +
// 2D joint heatmaps" inputs of the paper's supplementary Table 6): the
// silhouette cropped by `crop` (crop.resolution must be encoding.resolution)
// as a 0/1 float mask, bilinear, thresholded at 0.5 (so the crop's edge lands
// where the source's does, at any scale), or with supersample > 1 cropped at
// supersample x the resolution and area-averaged; joints below
// input.joint_threshold (and, with drop_out_of_frame, outside the crop) get
// an all-zero heatmap.
// silhouette: [H,W] CV_8UC1 or CV_8UC3 (first channel used); pixels count as
// person when > half the image's maximum (works for 0/1 and 0/255 masks).
// joints17x3: [17,3] (x, y, confidence) in source pixels, COCO-17 order.
Proxy make_proxy(const cv::Mat& silhouette, const float* joints17x3, const CropTransform& crop,
                 const ProxyEncoding& encoding, const ProxyInputOptions& input = {});

// [B,18,R,R] float32 CPU tensor from proxies of one resolution.
at::Tensor stack_proxies(const std::vector<Proxy>& proxies);

// The proxies of the person's left/right mirror image: `proxies` [B,18,H,W]
// float32 (any device) -> the same shape, every channel flipped along W
// (pixel col -> W-1-col, i.e. x -> W - x in the continuous crop frame, a
// reflection about the crop's centre) and heatmap j moved to channel
// 1 + kCocoMirror[j] (the person's left joints become their right ones).
// Exactly what drawing the mirrored body's silhouette and joints gives, up to
// the rasteriser's rounding. Involution: mirror(mirror(x)) == x.
at::Tensor mirror_proxies(const at::Tensor& proxies);

// The proxies of a crop `zoom` times closer about its centre: `proxies`
// [B,18,H,W] float32 (any device) -> the same shape, every channel resampled
// bilinearly (align_corners = false, zero outside) so that the point at
// normalised crop coordinate u ∈ [−1,1]² moves to zoom·u. zoom > 1 enlarges
// the person (and crops their border), zoom < 1 shrinks them. The
// silhouette's coverage and the heatmaps are resampled as images: the
// heatmaps' σ scales by zoom (within the training's framing jitter for
// |zoom − 1| ≤ 0.2), and a 0/1 silhouette comes out soft at its edge (the
// caller re-binarises it if its model takes 0/1 masks). zoom in (0, 8].
at::Tensor zoom_proxies(const at::Tensor& proxies, double zoom);

}  // namespace mshape::encoding
