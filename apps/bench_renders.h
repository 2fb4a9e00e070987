#pragma once
// Photo-like renders with known truth, shared by `bench keypoints` and
// `bench masks` (apps/bench_renders.cpp): a body of random shape (β ~ N(0, 1),
// clipped to ±2) in a pose of the synthetic pose sampler (every family),
// turned to a random heading, rendered as the embedded sample group is
// (demo/samples.h: clothes, wall and floor, Lambert shading). With probability
// `truncate_prob` the photo is cut through the body, as in a half-length
// portrait: the rows below 40-85 % of the person's height are dropped (and,
// for a quarter of those, one side beyond 60-90 % of the width).

#include <array>
#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "body/body_model.h"
#include "body/default_model.h"
#include "core/cli.h"
#include "core/random.h"
#include "synth/pose.h"

namespace mshape::bench {

// The truth of a COCO joint in the cut photo:
//   kOutOfFrame  its projection is outside the photo;
//   kHidden      in the photo, but its own body part (synth::kCocoJointParts,
//                the rule of training's visibility_own_part) covers under 17 %
//                of a window of radius 3.75 % of the person's height around
//                it: the joint is behind another part of the body;
//   kVisible     otherwise.
enum Truth { kVisible = 0, kHidden = 1, kOutOfFrame = 2 };
constexpr const char* kTruthNames[3] = {"visible", "hidden", "out_of_frame"};

struct Shot {
  cv::Mat rgb;    // CV_8UC3 RGB, the cut photo
  cv::Mat mask;   // CV_8UC1 255 = person (exact), the cut photo's pixels
  cv::Mat parts;  // CV_32SC1 SMPL part label 0..23 of the surface seen, -1 = none
  std::array<float, 17 * 3> joints{};  // (x, y, -) in the cut photo's pixels
  std::array<Truth, 17> truth{};
  double person_height = 0;  // pixels, the whole (uncut) body
};

// The command-line options of both render benches.
struct RenderBenchOptions {
  int images = 200;
  int64_t seed =
      0;  // bodies, poses, headings and cuts: image i uses Rng(seed, "bench_keypoints", i)
  double truncate = 0.5;  // probability of cutting a photo through the body
  std::string models = "data/models/detectors";
  std::string body_path = body::kDefaultBodyModelPath;
  int threads = 2;
  std::string out_dir;
  // Adds --images, --seed, --truncate, --models, --body, --threads and --out
  // (described by `out_help`) to `cli`.
  void add_to(Cli& cli, const std::string& out_help);
  // Throws mshape::Error naming the option: --images < 1, --truncate outside [0,1].
  void check() const;
};

// One render drawn from `rng`.
Shot make_shot(body::BodyModelImpl& body, const synth::PoseSampler& sampler, double truncate_prob,
               Rng& rng);

}  // namespace mshape::bench
