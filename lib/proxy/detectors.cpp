#include "proxy/detectors.h"

#include "core/torch_api.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace mshape::proxy {

cv::Mat sample_square(const cv::Mat& rgb, double cx, double cy, double side, int R,
                      encoding::CropTransform* crop) {
  MSHAPE_CHECK(!rgb.empty() && rgb.type() == CV_8UC3, "sample_square: expected CV_8UC3 RGB");
  *crop = encoding::square_crop(cx, cy, side, R);
  // Shrinking by more than 2x: area-average the picture first to about twice
  // the crop's scale, then warp (bilinear from 2x is nearly alias-free).
  if (crop->scale < 0.5) {
    const double f = std::min(1.0, 2.0 * crop->scale);
    const int w = std::max(1, int(std::lround(rgb.cols * f)));
    const int h = std::max(1, int(std::lround(rgb.rows * f)));
    cv::Mat small;
    cv::resize(rgb, small, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    // Source pixel u maps to u * w / cols in `small` (continuous frame); the
    // warp below is encoding::warp_crop's with one scale per axis.
    const double kx = crop->scale * rgb.cols / w, ky = crop->scale * rgb.rows / h;
    const cv::Mat m = (cv::Mat_<double>(2, 3) << kx, 0.0, crop->offset_x + 0.5 * kx - 0.5, 0.0, ky,
                       crop->offset_y + 0.5 * ky - 0.5);
    cv::Mat out;
    cv::warpAffine(small, out, m, cv::Size(R, R), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                   cv::Scalar::all(0));
    return out;
  }
  return encoding::warp_crop(rgb, *crop, false);
}

namespace {

int square_resolution(const TfjsGraph& g, const std::string& path) {
  MSHAPE_CHECK(!g.inputs().empty() && g.inputs()[0].shape.size() == 4, path,
               ": expected one [1,R,R,3] signature input");
  const auto& s = g.inputs()[0].shape;
  MSHAPE_CHECK(s[1] > 0 && s[1] == s[2] && s[3] == 3, path, ": expected a [1,R,R,3] input");
  return int(s[1]);
}

at::Tensor mat_to_nhwc(const cv::Mat& square, int R, const char* who) {
  MSHAPE_CHECK(square.type() == CV_8UC3 && square.rows == R && square.cols == R, who,
               ": expected a CV_8UC3 ", R, "x", R, " picture, got ", square.cols, "x", square.rows);
  cv::Mat c = square.isContinuous() ? square : square.clone();
  return torch::from_blob(c.data, {1, R, R, 3}, torch::kUInt8).clone();
}

}  // namespace

MoveNet::MoveNet(const std::string& json_path) : graph_(TfjsGraph::load(json_path)) {
  resolution_ = square_resolution(graph_, json_path);
}

at::Tensor MoveNet::run(const at::Tensor& input) const {
  const auto out = graph_.run({{graph_.inputs()[0].name, input}});
  MSHAPE_CHECK(out.at(0).numel() == 17 * 3, graph_.path(), ": expected a [1,1,17,3] output");
  return out[0].reshape({17, 3});
}

Keypoints MoveNet::detect(const cv::Mat& square) const {
  const at::Tensor kp = run(mat_to_nhwc(square, resolution_, "MoveNet").to(torch::kInt))
                            .to(torch::kFloat)
                            .contiguous();
  const float* p = kp.data_ptr<float>();
  Keypoints k;
  for (int j = 0; j < 17; ++j) {
    k[3 * j] = p[3 * j + 1] * resolution_;  // (y, x) normalised -> (x, y) pixels
    k[3 * j + 1] = p[3 * j] * resolution_;
    k[3 * j + 2] = p[3 * j + 2];
  }
  return k;
}

PersonSegmenter::PersonSegmenter(const std::string& json_path)
    : graph_(TfjsGraph::load(json_path)) {
  resolution_ = square_resolution(graph_, json_path);
  // Picked by shape, not by name: the TFJS conversions name outputs after
  // internal nodes ("activation_10:0", "Identity_1:0").
  int found = 0, scores = 0;
  std::string score;
  for (const auto& o : graph_.outputs()) {
    const auto& s = o.shape;
    if (s.size() == 4 && s[1] == resolution_ && s[2] == resolution_ && s[3] == 1) {
      output_ = o.name;
      ++found;
    }
    if (s.size() == 2 && s[1] == 1) {
      score = o.name;
      ++scores;
    }
  }
  MSHAPE_CHECK(found == 1, json_path, ": expected exactly one [*,", resolution_, ",", resolution_,
               ",1] probability output, found ", found);
  if (scores == 1) presence_ = score;
}

at::Tensor PersonSegmenter::run(const at::Tensor& input, float* presence) const {
  // The presence score comes from the same graph pass: asking for it costs
  // one more fetched output, not a second run.
  const bool want = presence != nullptr && has_presence();
  std::vector<std::string> names{output_};
  if (want) names.push_back(presence_);
  const auto out = graph_.run({{graph_.inputs()[0].name, input}}, names);
  MSHAPE_CHECK(out.at(0).numel() == int64_t(resolution_) * resolution_, graph_.path(),
               ": expected a [1,R,R,1] output");
  if (want) {
    MSHAPE_CHECK(out.at(1).numel() == 1, graph_.path(), ": expected a [1,1] presence output");
    *presence = out[1].to(torch::kFloat).item<float>();
  } else if (presence != nullptr) {
    *presence = -1.f;
  }
  return out[0].reshape({resolution_, resolution_});
}

cv::Mat PersonSegmenter::segment(const cv::Mat& square, float* presence) const {
  const at::Tensor x = mat_to_nhwc(square, resolution_, "PersonSegmenter").to(torch::kFloat) / 255;
  const at::Tensor p = run(x, presence).to(torch::kFloat).contiguous();
  cv::Mat out(resolution_, resolution_, CV_32FC1);
  std::copy(p.data_ptr<float>(), p.data_ptr<float>() + p.numel(), out.ptr<float>());
  return out;
}

}  // namespace mshape::proxy
