// `bench keypoints`: what the embedded front end's keypoint scores say about
// each joint, measured on photo-like renders whose truth is known (issue #14
// point 6: the paper's joint threshold t = 0.025 was set for Keypoint R-CNN's
// heatmap maxima; MoveNet's scores are on another scale).
//
//   bench keypoints [--images 200] [--seed 0] [--truncate 0.5] [--models DIR]
//                   [--body PATH] [--threads 2] [--out DIR]
//
// Each image: a render of apps/bench_renders.h (random body, pose and
// heading; half of them cut through the body), with the truth of each of the
// 17 COCO joints: visible, hidden (behind another part of the body) or out of
// frame (bench_renders.h says how each is decided). The hidden rule's window
// is the training rule's (radius 8 px, 50 pixels at 256² with the person
// ~213 px tall) in units of the person's height.
//
// Output (key=value lines, as the other benches):
//   keypoints images=... persons=... joints=... visible=... hidden=... out_of_frame=...
//   score truth=<class> n=... p10=... median=... p90=...
//   threshold t=... kept=... precision=... recall=... f1=... wrong=...
//     precision/recall/F1 of "score >= t" against "visible"; wrong = kept
//     joints out of frame or more than 10 % of the person's height from the
//     truth (what would mislead the network and the refinement).
//   border margin=... t=... near=... near_wrong=... f1=... wrong=...
//     the same after also dropping kept joints whose detection lies within
//     margin x max(W, H) of the photo's edge (MoveNet cannot place a joint
//     outside its input, so an out-of-frame joint lands on the edge).
//   rule t=... margin=... truth=<class> n=... kept=... error_p10=... error_median=... error_p90=...
//     what the front end's default rule (score_threshold, edge_margin) keeps
//     of each class, and the kept joints' error (fraction of the height).
// --out DIR writes the first 24 photos with the detections drawn (green:
// kept at t = 0.025 and visible, red: kept and wrong, grey: dropped).

#include "bench_keypoints.h"
#include "bench_common.h"
#include "bench_renders.h"

#include "core/torch_api.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "body/body_model.h"
#include "body/default_model.h"
#include "core/cli.h"
#include "core/error.h"
#include "core/random.h"
#include "core/threads.h"
#include "demo/samples.h"
#include "encoding/encoding.h"
#include "io/image.h"
#include "proxy/front_end.h"
#include "synth/augment.h"
#include "synth/pose.h"

namespace {

using mshape::bench::kOutOfFrame;
using mshape::bench::kTruthNames;
using mshape::bench::kVisible;
using mshape::bench::make_shot;
using mshape::bench::Shot;
using mshape::bench::Truth;

struct Joint {
  float score = 0;
  Truth truth = kVisible;
  float error = 0;   // detection to truth, fraction of the person's height
  float border = 0;  // detection to the nearest photo edge, fraction of max(W, H)
};

using mshape::bench::quantiles;

bool wrong(const Joint& j) { return j.truth == kOutOfFrame || j.error > 0.10f; }

struct Score {
  int64_t kept = 0, near = 0, near_wrong = 0, wrong = 0;
  double precision = 0, recall = 0, f1 = 0;
};

// Kept = score >= t and, when margin >= 0, not within margin of the edge.
Score score(const std::vector<Joint>& joints, double t, double margin) {
  Score s;
  int64_t tp = 0, visible = 0;
  for (const auto& j : joints) {
    visible += j.truth == kVisible;
    if (j.score < t) continue;
    if (margin >= 0 && j.border < margin) {
      ++s.near;
      s.near_wrong += wrong(j);
      continue;
    }
    ++s.kept;
    tp += j.truth == kVisible;
    s.wrong += wrong(j);
  }
  s.precision = s.kept ? double(tp) / double(s.kept) : 0;
  s.recall = visible ? double(tp) / double(visible) : 0;
  s.f1 = s.precision + s.recall > 0 ? 2 * s.precision * s.recall / (s.precision + s.recall) : 0;
  return s;
}

// Joint j of `shot` as the front end detected it in `fe`.
Joint measure(const Shot& shot, const mshape::proxy::FrontEndResult& fe, int j) {
  Joint jt;
  const float x = fe.keypoints[3 * j], y = fe.keypoints[3 * j + 1];
  jt.score = fe.keypoints[3 * j + 2];
  jt.truth = shot.truth[j];
  jt.error =
      float(std::hypot(x - shot.joints[3 * j], y - shot.joints[3 * j + 1]) / shot.person_height);
  jt.border =
      float(std::min({double(x), double(y), shot.rgb.cols - double(x), shot.rgb.rows - double(y)}) /
            double(std::max(shot.rgb.cols, shot.rgb.rows)));
  return jt;
}

void draw(const Shot& shot, const mshape::proxy::FrontEndResult& fe, const std::string& path) {
  cv::Mat img = shot.rgb.clone();
  for (int j = 0; j < 17; ++j) {
    const Joint jt = measure(shot, fe, j);
    const cv::Scalar c = jt.score < 0.025 ? cv::Scalar(150, 150, 150)
                         : wrong(jt)      ? cv::Scalar(230, 30, 30)
                                          : cv::Scalar(30, 200, 30);
    cv::circle(img, cv::Point(int(fe.keypoints[3 * j]), int(fe.keypoints[3 * j + 1])), 4, c, -1,
               cv::LINE_AA);
  }
  mshape::io::save_png(path, img);
}

}  // namespace

int bench_keypoints_main(const std::vector<std::string>& args) {
  mshape::Cli cli("bench keypoints",
                  "Embedded front end: keypoint scores against the true visibility of each joint "
                  "on renders (joint threshold and edge rule).");
  mshape::bench::RenderBenchOptions ro;
  ro.add_to(cli, "write the first 24 photos with detections");
  if (const int rc = mshape::bench::parse_args(cli, args, "bench keypoints"); rc >= 0) return rc;
  try {
    ro.check();
    ro.threads = mshape::set_num_threads(ro.threads);
    mshape::body::BodyModelOptions bo;
    bo.model_path = ro.body_path;
    mshape::body::BodyModel body(bo);
    mshape::proxy::FrontEndOptions fo;
    fo.embedded.models_dir = ro.models;
    // The raw detections are measured: the rules this bench chooses
    // (score_threshold, edge_margin) must not decide who is found.
    fo.embedded.score_threshold = 0;
    fo.embedded.edge_margin = 0;
    // The keypoints do not depend on the proxy's encoding; the default one.
    const auto fe = mshape::proxy::make_front_end(fo, mshape::encoding::ProxyEncoding{});
    const mshape::synth::PoseSampler sampler;
    if (!ro.out_dir.empty()) std::filesystem::create_directories(ro.out_dir);

    std::vector<Joint> joints;
    int persons = 0, cut = 0;
    for (int i = 0; i < ro.images; ++i) {
      mshape::Rng rng(uint64_t(ro.seed), mshape::stream_id("bench_keypoints"), uint64_t(i));
      const Shot shot = make_shot(*body, sampler, ro.truncate, rng);
      cut += shot.rgb.rows < 480 || shot.rgb.cols < 360;
      mshape::proxy::FrontEndResult res;
      try {
        res = fe->process(shot.rgb, "render_" + std::to_string(i));
      } catch (const mshape::proxy::NoPersonError&) {
        continue;  // counted by persons < images
      }
      ++persons;
      for (int j = 0; j < 17; ++j) joints.push_back(measure(shot, res, j));
      if (!ro.out_dir.empty() && i < 24)
        draw(shot, res, ro.out_dir + "/render_" + std::to_string(i) + ".png");
    }
    int64_t counts[3] = {0, 0, 0};
    std::vector<float> scores[3];
    for (const auto& j : joints) {
      ++counts[j.truth];
      scores[j.truth].push_back(j.score);
    }
    std::printf("# machine: cores=%d threads=%d\n", mshape::hardware_threads(), ro.threads);
    std::printf(
        "keypoints images=%d cut=%d persons=%d joints=%zu visible=%lld hidden=%lld "
        "out_of_frame=%lld\n",
        ro.images, cut, persons, joints.size(), (long long)counts[0], (long long)counts[1],
        (long long)counts[2]);
    for (int c = 0; c < 3; ++c) {
      const auto q = quantiles(scores[c]);
      std::printf("score truth=%s n=%zu p10=%.3f median=%.3f p90=%.3f\n", kTruthNames[c],
                  scores[c].size(), q.p10, q.median, q.p90);
    }
    for (double t : {0.025, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5}) {
      const auto s = score(joints, t, -1);
      std::printf("threshold t=%.3f kept=%lld precision=%.3f recall=%.3f f1=%.3f wrong=%lld\n", t,
                  (long long)s.kept, s.precision, s.recall, s.f1, (long long)s.wrong);
    }
    for (double t : {0.025, 0.1, 0.2, 0.3})
      for (double m : {0.005, 0.01, 0.02, 0.03}) {
        const auto s = score(joints, t, m);
        std::printf(
            "border margin=%.3f t=%.3f near=%lld near_wrong=%lld kept=%lld precision=%.3f "
            "recall=%.3f f1=%.3f wrong=%lld\n",
            m, t, (long long)s.near, (long long)s.near_wrong, (long long)s.kept, s.precision,
            s.recall, s.f1, (long long)s.wrong);
      }
    // What the front end's default rule leaves, per truth class: the share
    // kept and the kept joints' detection error (fractions of the person's
    // height), the figures the training's joint-removal and joint-noise
    // augmentations should reproduce (docs/detectors.md).
    const mshape::proxy::EmbeddedOptions rule;
    for (int c = 0; c < 3; ++c) {
      int64_t n = 0, kept = 0;
      std::vector<float> errors;
      for (const auto& j : joints) {
        if (j.truth != c) continue;
        ++n;
        if (j.score < rule.score_threshold || j.border < rule.edge_margin) continue;
        ++kept;
        errors.push_back(j.error);
      }
      const auto q = quantiles(errors);
      std::printf(
          "rule t=%.3f margin=%.3f truth=%s n=%lld kept=%.3f error_p10=%.4f error_median=%.4f "
          "error_p90=%.4f\n",
          rule.score_threshold, rule.edge_margin, kTruthNames[c], (long long)n,
          n ? double(kept) / double(n) : 0.0, q.p10, q.median, q.p90);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench keypoints: %s\n", e.what());
    return 1;
  }
}
