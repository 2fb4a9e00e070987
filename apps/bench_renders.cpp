#include "bench_renders.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "demo/samples.h"
#include "synth/augment.h"

namespace mshape::bench {

void RenderBenchOptions::add_to(Cli& cli, const std::string& out_help) {
  cli.add_option("--images", images, "renders (default 200)");
  cli.add_option("--seed", seed, "seed of bodies, poses, headings and cuts");
  cli.add_option("--truncate", truncate, "probability of cutting the photo through the body");
  cli.add_option("--models", models, "detector model folder")->type_name("DIR");
  cli.add_option("--body", body_path, "SMPL-format body model npz")->type_name("PATH");
  cli.add_option("--threads", threads, "torch threads (default 2)");
  cli.add_option("--out", out_dir, out_help)->type_name("DIR");
}

void RenderBenchOptions::check() const {
  MSHAPE_CHECK(images >= 1, "--images must be >= 1, got ", images);
  MSHAPE_CHECK(truncate >= 0 && truncate <= 1, "--truncate must be in [0,1], got ", truncate);
}

// The render, cut as described in the header, with the truth of every joint.
Shot make_shot(body::BodyModelImpl& body, const synth::PoseSampler& sampler, double truncate_prob,
               Rng& rng) {
  demo::PhotoShot ps;
  ps.name = "shot";
  ps.pose.assign(72, 0.f);
  sampler.sample(rng, ps.pose.data());
  // Upright, any heading, a little lean: a person standing in front of a
  // camera, as the photos users bring.
  synth::yaw_pitch_roll_to_axis_angle(rng.uniform(-M_PI, M_PI), rng.uniform(-0.15, 0.15),
                                      rng.uniform(-0.1, 0.1), ps.pose.data());
  for (auto& b : ps.betas) b = float(std::clamp(rng.normal(), -2.0, 2.0));
  const auto r = demo::render_photo(body, ps);
  const cv::Rect box = cv::boundingRect(r.mask);
  cv::Rect keep(0, 0, r.rgb.cols, r.rgb.rows);
  if (box.area() > 0 && rng.bernoulli(truncate_prob)) {
    keep.height = std::max(64, int(box.y + rng.uniform(0.40, 0.85) * box.height));
    if (rng.bernoulli(0.25)) {
      const int w = std::max(64, int(rng.uniform(0.6, 0.9) * r.rgb.cols));
      keep.x = rng.bernoulli(0.5) ? 0 : r.rgb.cols - w;
      keep.width = w;
    }
    keep &= cv::Rect(0, 0, r.rgb.cols, r.rgb.rows);
  }
  Shot s;
  s.rgb = r.rgb(keep).clone();
  s.mask = r.mask(keep).clone();
  s.parts = r.parts(keep).clone();
  s.person_height = std::max(1, box.height);
  const int radius = std::max(2, int(std::lround(0.0375 * s.person_height)));
  const double min_pixels = 0.17 * (2 * radius + 1) * (2 * radius + 1);
  for (int j = 0; j < 17; ++j) {
    const float u = r.joints[3 * j] - float(keep.x), v = r.joints[3 * j + 1] - float(keep.y);
    s.joints[3 * j] = u;
    s.joints[3 * j + 1] = v;
    if (!(u >= 0 && v >= 0 && u < keep.width && v < keep.height)) {
      s.truth[j] = kOutOfFrame;
      continue;
    }
    int own = 0;
    const int cu = int(u) + keep.x, cv0 = int(v) + keep.y;
    for (int y = std::max(keep.y, cv0 - radius); y <= std::min(keep.br().y - 1, cv0 + radius); ++y)
      for (int x = std::max(keep.x, cu - radius); x <= std::min(keep.br().x - 1, cu + radius);
           ++x) {
        const int32_t p = r.parts.at<int32_t>(y, x);
        for (int q : synth::kCocoJointParts[size_t(j)]) own += q >= 0 && p == q;
      }
    s.truth[j] = own >= min_pixels ? kVisible : kHidden;
  }
  return s;
}

}  // namespace mshape::bench
