#pragma once
// The embedded detectors, each a TFJS graph model run by proxy/tfjs_graph.h
// (models: scripts/fetch_models.sh, docs/detectors.md):
//  - MoveNet SinglePose (Thunder 256², Lightning 192²): 17 COCO keypoints with
//    scores for the most prominent person of a square picture;
//  - person segmentation (256²), per-pixel person probability, from either
//    MediaPipe selfie segmentation (selfie.json: made for video calls, upper
//    bodies) or the segmentation output of MediaPipe BlazePose GHUM full
//    (blazepose-full.json: made for whole bodies; its landmark outputs are
//    not used).
//
// Pictures are cv::Mat CV_8UC3 RGB. Coordinates are the continuous pixel frame
// of encoding/proxy.h (pixel (col,row) covers [col,col+1) x [row,row+1)).

#include <array>
#include <string>

#include <ATen/core/Tensor.h>
#include <opencv2/core.hpp>

#include "encoding/proxy.h"
#include "proxy/tfjs_graph.h"

namespace mshape::proxy {

// 17 x (x, y, score), COCO-17 order.
using Keypoints = std::array<float, 17 * 3>;

// The square region of `rgb` of side `side` (source pixels) centred at
// (cx, cy), resampled to R x R (zero outside the picture). Large reductions
// are area-averaged first (a plain bilinear warp would alias), so the crop
// looks like a downsized photo. Returns the crop; *crop gets the transform.
cv::Mat sample_square(const cv::Mat& rgb, double cx, double cy, double side, int R,
                      encoding::CropTransform* crop);

class MoveNet {
 public:
  // `json_path`: movenet-thunder.json or movenet-lightning.json.
  explicit MoveNet(const std::string& json_path);
  int resolution() const { return resolution_; }  // 256 (thunder) or 192 (lightning)

  // Raw graph: [1,R,R,3] int32 RGB 0..255 -> [17,3] float32 (y, x, score),
  // y and x normalised to the input.
  at::Tensor run(const at::Tensor& input) const;
  // `square`: CV_8UC3 RGB, resolution() x resolution(). Keypoints in its pixels.
  Keypoints detect(const cv::Mat& square) const;

 private:
  TfjsGraph graph_;
  int resolution_ = 0;
};

// A graph with one [1,R,R,3] float RGB input in [0,1] and exactly one
// signature output of shape [*,R,R,1], the person probability (selfie.json's
// only output; blazepose-full.json's "activation_segmentation", a sigmoid,
// among four landmark outputs that are never computed). A signature output
// of shape [*,1], if there is exactly one, is the model's person-presence
// score (blazepose-full.json's "output_poseflag", a sigmoid: low when the
// crop does not hold the whole body BlazePose was trained on). Throws naming
// the file if no output or several outputs have the probability's shape.
class PersonSegmenter {
 public:
  explicit PersonSegmenter(const std::string& json_path);
  int resolution() const { return resolution_; }  // 256 for both models
  bool has_presence() const { return !presence_.empty(); }

  // Raw graph: [1,R,R,3] float32 RGB in [0,1] -> [R,R] float32 probability.
  // `presence` (optional) gets the presence score in [0,1], or -1 for a model
  // without one; the same graph pass computes both.
  at::Tensor run(const at::Tensor& input, float* presence = nullptr) const;
  // `square`: CV_8UC3 RGB, resolution() x resolution() -> CV_32FC1 [R,R] in
  // [0,1]; `presence` as for run().
  cv::Mat segment(const cv::Mat& square, float* presence = nullptr) const;

 private:
  TfjsGraph graph_;
  int resolution_ = 0;
  std::string output_;    // the probability's signature output name
  std::string presence_;  // the presence score's, or empty
};

}  // namespace mshape::proxy
