#pragma once
// The proxy encoding: the network's input, one home for how it is made.
// This header: the parameters and the drawing (torch- and OpenCV-free);
// encoding/proxy.h builds proxies from images (OpenCV) and stacks them (ATen).
//
// A proxy is [18,R,R] float32: channel 0 = the person's silhouette (0/1, or
// with supersample > 1 the covered fraction of each pixel, 0..1), channels
// 1..17 = COCO-17 Gaussian heatmaps exp(-d² / (2σ²)) of the joints,
// evaluated at pixel centres, zero for joints not drawn and beyond
// `heatmap_truncate` σ (in x or y) from the joint. COCO-17 order: nose,
// l-eye, r-eye, l-ear, r-ear, l-shoulder, r-shoulder, l-elbow, r-elbow,
// l-wrist, r-wrist, l-hip, r-hip, l-knee, r-knee, l-ankle, r-ankle ("left" =
// the person's left).
//
// ProxyEncoding holds the parameters a network is trained on; the model file
// stores them (pipeline/model_file.h ModelInfo::encoding), the generator
// draws its training proxies with them (synth.resolution, ... in the training
// config), and every consumer (eval, the demo, training validation) builds
// its proxies from the model's. The per-input choices that are not the
// network's (how a dataset's or a detector's box and joints are read:
// bbox_scale, joint_threshold, drop_out_of_frame) are ProxyInputOptions.
//
// Coordinates: the continuous pixel frame of render/camera.h (pixel (col,row)
// covers [col,col+1) x [row,row+1), centre at +0.5), for the source image and
// for the crop (encoding/framing.h).

#include <cstdint>

#include "core/options.h"

namespace mshape::encoding {

constexpr int kNumJoints = 17;                // COCO-17 heatmaps
constexpr int kNumChannels = 1 + kNumJoints;  // silhouette + heatmaps
// COCO-17 left/right partner of each joint (itself for the nose): the
// heatmap a proxy's mirror image draws joint j in (encoding/proxy.h
// mirror_proxies).
constexpr int kCocoMirror[kNumJoints] = {0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15};

// The network's input encoding. Config keys (flattened into their parent:
// synth.resolution, ..., and the model file's info): resolution,
// heatmap_sigma, heatmap_truncate, supersample.
struct ProxyEncoding {
  int resolution = 256;           // proxy H = W, pixels (paper: 256); 16..4096
  double heatmap_sigma = 4.0;     // σ in pixels at 256², scaled by resolution / 256 at use; > 0
  double heatmap_truncate = 4.0;  // heatmaps are zero beyond this many σ; > 0
  // Silhouette channel: 1 = 0/1 mask (paper); > 1 (up to 8) = the covered
  // fraction of each pixel at supersample² samples per pixel (the generator
  // renders supersampled; a high-resolution mask is area-averaged, as
  // make_proxy does).
  int supersample = 1;
  void visit(OptionsVisitor& v) {
    v.field("resolution", resolution);
    v.field("heatmap_sigma", heatmap_sigma);
    v.field("heatmap_truncate", heatmap_truncate);
    v.field("supersample", supersample);
  }
  // The one range check; errors name the key ("resolution: ...").
  void check() const;
  bool operator==(const ProxyEncoding& o) const {
    return resolution == o.resolution && heatmap_sigma == o.heatmap_sigma &&
           heatmap_truncate == o.heatmap_truncate && supersample == o.supersample;
  }
  bool operator!=(const ProxyEncoding& o) const { return !(*this == o); }
};

// How an input's own silhouette and joints are read into the encoding (a
// dataset's stored box and 2D joints, the detector front end's keypoints):
// the caller's choices, not the network's. Config keys as the fields (e.g.
// front_end.proxy.bbox_scale).
struct ProxyInputOptions {
  double bbox_scale = 1.2;         // crop side = person box side x this (STRAPS/successor); > 0
  double joint_threshold = 0.025;  // confidence below this: joint not drawn (paper, t = 0.025)
  bool drop_out_of_frame = true;   // joints outside the crop are not drawn (training's rule (1))
  void visit(OptionsVisitor& v) {
    v.field("bbox_scale", bbox_scale);
    v.field("joint_threshold", joint_threshold);
    v.field("drop_out_of_frame", drop_out_of_frame);
  }
  void check() const;
};

// The planes draw_proxy reads (views, not owned), at the proxy's resolution.
struct ProxyPlanes {
  int width = 0, height = 0;
  const uint8_t* silhouette = nullptr;  // [H*W] 0/1
  const float* coverage = nullptr;      // [H*W] covered fraction 0..1, or null (0/1 silhouette)
  const float* joints = nullptr;        // [17*2] (u, v) pixels
  const uint8_t* visible = nullptr;     // [17] 1 = drawn
};

// Writes the proxy [18,H,W] float32 to `out`: channel 0 = coverage when
// given, else the silhouette; channels 1..17 = the heatmaps of the visible
// joints. `sigma` in pixels at the current resolution (heatmap_sigma x
// resolution / 256), `truncate` in σ. The training generator and make_proxy
// both draw through this, so training and evaluation inputs agree to the bit.
void draw_proxy(const ProxyPlanes& planes, double sigma, double truncate, float* out);

}  // namespace mshape::encoding
