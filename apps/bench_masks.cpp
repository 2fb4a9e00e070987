// `bench masks`: how the embedded front end's person masks differ from the
// exact silhouettes, on photo-like renders (issue #14 point 6: "measure how the
// embedded front end's masks differ from exact masks ... IoU distribution, and
// where the errors are"), and the same statistics for the training's
// segmentation-error augmentation (synth::mask_errors) applied to the exact
// masks, so its options can be set to what the front end does.
//
//   bench masks [--images 200] [--seed 0] [--truncate 0.5] [--models DIR]
//               [--body PATH] [--threads 2] [--out DIR]
//               [--resolution R] [--simulate] [--set-mask KEY=VALUE ...]
//               [--set-front-end KEY=VALUE ...]
//
// Each image: a render of apps/bench_renders.h (random body, pose, heading;
// half of them cut through the body). The exact mask T is the render's; the
// measured mask P is the front end's selected person (or, with --simulate,
// T through synth::mask_errors with synth.augment.mask options set by
// --set-mask, e.g. --set-mask boundary_prob=1). --set-front-end sets a
// front_end option (e.g. embedded.segmentation_model=selfie). h is the person's height in
// pixels. With --resolution R both masks are first taken to the proxy's scale
// (the front end's crop of the person's box x 1.2 and make_proxy's resampling), where
// errors below a proxy pixel vanish as they do for the network. Every error
// pixel is put in one class:
//   boundary_fn / boundary_fp  missed / extra pixels within 0.02 h of T's
//                              boundary (an edge drawn a little in or out);
//   hole_limb / hole_core      missed pixels deeper inside T, on a limb part
//                              (upper arm, forearm, wrist, hand, shin, foot:
//                              thin parts lost whole) or on the torso, head
//                              and thighs (holes);
//   blob                       extra pixels farther than 0.02 h outside T
//                              (background merged into the person).
// Output (key=value lines, as the other benches):
//   masks images=... persons=... source=front_end|simulated
//   iou n=... p10=... median=... mean=... p90=...
//   error class=<c> mean=... p90=... images_over_1pct=...
//     the class's pixels as a percentage of T's area, per image; the last
//     field is the share of images where it exceeds 1 % of the area;
//   shift p10=... median=... p90=...
//     (boundary_fp - boundary_fn) / T's boundary length, in units of h: the
//     mean outward displacement of the edge (> 0 grown, < 0 shrunk);
//   part name=<p> missed=...   share of the part's pixels missing, over all images.
// --out DIR writes the first 24 comparisons (white: both, red: missed,
// blue: extra) as PNGs.

#include "bench_masks.h"
#include "bench_common.h"
#include "bench_renders.h"

#include "core/torch_api.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "body/body_model.h"
#include "body/default_model.h"
#include "core/cli.h"
#include "core/error.h"
#include "core/random.h"
#include "core/threads.h"
#include "encoding/encoding.h"
#include "encoding/framing.h"
#include "encoding/proxy.h"
#include "io/config.h"
#include "io/image.h"
#include "proxy/front_end.h"
#include "synth/augment.h"
#include "synth/pose.h"

namespace {

constexpr int kClasses = 5;
constexpr const char* kClassNames[kClasses] = {"boundary_fn", "boundary_fp", "hole_limb",
                                               "hole_core", "blob"};
// SMPL part labels grouped for the part line; "limb" parts are the thin ones
// a segmenter loses whole (hole_limb).
struct PartGroup {
  const char* name;
  std::vector<int> labels;
  bool limb;
};
const std::vector<PartGroup>& part_groups() {
  static const std::vector<PartGroup> g = {
      {"head", {15, 12}, false},      {"torso", {0, 3, 6, 9, 13, 14}, false},
      {"thighs", {1, 2}, false},      {"shins", {4, 5}, true},
      {"feet", {7, 8, 10, 11}, true}, {"upper_arms", {16, 17}, true},
      {"forearms", {18, 19}, true},   {"hands", {20, 21, 22, 23}, true},
  };
  return g;
}

struct ImageStats {
  double iou = 0;
  std::array<double, kClasses> error{};  // % of T's area
  double shift = 0;                      // units of h
};

struct Totals {
  std::vector<ImageStats> images;
  std::map<std::string, std::array<int64_t, 2>> parts;  // name -> (missed, total)
};

// A mask as the proxy sees it: the front end's crop of the exact mask's box
// (encoding::person_crop, bbox_scale 1.2) and make_proxy's resampling (0/1
// float, bilinear, 0.5 threshold; part labels nearest, shifted by one so that
// the zero fill outside the photo stays "no part").
cv::Mat to_proxy_mask(const cv::Mat& m, const mshape::encoding::CropTransform& crop) {
  cv::Mat binary = m > 0;
  binary.convertTo(binary, CV_32F, 1.0 / 255);
  return mshape::encoding::warp_crop(binary, crop) >= 0.5f;
}
cv::Mat to_proxy_parts(const cv::Mat& parts, const mshape::encoding::CropTransform& crop) {
  cv::Mat shifted, out;
  parts.convertTo(shifted, CV_32F, 1.0, 1.0);
  mshape::encoding::warp_crop(shifted, crop, /*nearest=*/true).convertTo(out, CV_32S, 1.0, -1.0);
  return out;
}

void measure(const mshape::bench::Shot& shot0, const cv::Mat& predicted0, int resolution,
             Totals& totals, const std::string& png) {
  mshape::bench::Shot shot;
  cv::Mat predicted = predicted0;
  shot.person_height = shot0.person_height;
  shot.mask = shot0.mask;
  shot.parts = shot0.parts;
  if (resolution > 0) {
    mshape::encoding::PersonBox box;
    if (!mshape::encoding::person_box(shot0.mask.data, shot0.mask.cols, shot0.mask.rows,
                                      shot0.mask.step, nullptr, 0, &box))
      return;
    const auto crop = mshape::encoding::person_crop(box, 1.2, resolution);
    shot.mask = to_proxy_mask(shot0.mask, crop);
    shot.parts = to_proxy_parts(shot0.parts, crop);
    predicted = to_proxy_mask(predicted0, crop);
    shot.person_height = shot0.person_height * crop.scale;
  }
  const cv::Mat t = shot.mask > 0, p = predicted > 0;
  const double h = std::max(1.0, shot.person_height), band = 0.02 * h;
  cv::Mat inside, outside;  // distance to the nearest pixel of the other class
  cv::distanceTransform(t, inside, cv::DIST_L2, 3);
  cv::distanceTransform(~t, outside, cv::DIST_L2, 3);
  std::array<int, 24> part_group{};
  part_group.fill(-1);
  const auto& groups = part_groups();
  for (size_t g = 0; g < groups.size(); ++g)
    for (int l : groups[g].labels) part_group[size_t(l)] = int(g);
  std::array<int64_t, kClasses> count{};
  std::vector<std::array<int64_t, 2>> per_part(groups.size(), {0, 0});
  int64_t area = 0, inter = 0, uni = 0, perimeter = 0;
  cv::Mat picture(t.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int y = 0; y < t.rows; ++y)
    for (int x = 0; x < t.cols; ++x) {
      const bool tv = t.at<uint8_t>(y, x) != 0, pv = p.at<uint8_t>(y, x) != 0;
      area += tv;
      inter += tv && pv;
      uni += tv || pv;
      if (tv && inside.at<float>(y, x) <= 1.f) ++perimeter;
      const int32_t label = shot.parts.at<int32_t>(y, x);
      const int g = label >= 0 && label < 24 ? part_group[size_t(label)] : -1;
      if (tv && g >= 0) {
        ++per_part[size_t(g)][1];
        per_part[size_t(g)][0] += !pv;
      }
      if (tv && !pv) {
        const bool limb = g >= 0 && groups[size_t(g)].limb;
        ++count[inside.at<float>(y, x) <= band ? 0 : limb ? 2 : 3];
        picture.at<cv::Vec3b>(y, x) = {230, 40, 40};
      } else if (!tv && pv) {
        ++count[outside.at<float>(y, x) <= band ? 1 : 4];
        picture.at<cv::Vec3b>(y, x) = {40, 90, 230};
      } else if (tv) {
        picture.at<cv::Vec3b>(y, x) = {235, 235, 235};
      }
    }
  if (area == 0) return;
  ImageStats s;
  s.iou = uni ? double(inter) / double(uni) : 0;
  for (int c = 0; c < kClasses; ++c)
    s.error[size_t(c)] = 100.0 * double(count[size_t(c)]) / double(area);
  s.shift = perimeter ? double(count[1] - count[0]) / double(perimeter) / h : 0;
  totals.images.push_back(s);
  for (size_t g = 0; g < groups.size(); ++g) {
    auto& tot = totals.parts[groups[g].name];
    tot[0] += per_part[g][0];
    tot[1] += per_part[g][1];
  }
  if (!png.empty()) mshape::io::save_png(png, picture);
}

// The exact mask through the training's augmentation, at the photo's
// resolution (its sizes are fractions of h, so the resolution does not
// matter): what --simulate measures instead of the front end.
cv::Mat simulate(const mshape::bench::Shot& shot, const mshape::synth::MaskErrorOptions& o,
                 mshape::Rng& rng) {
  mshape::synth::SampleFrame f;
  f.width = shot.mask.cols;
  f.height = shot.mask.rows;
  f.silhouette.resize(size_t(f.width) * f.height);
  for (int i = 0; i < f.width * f.height; ++i)
    f.silhouette[size_t(i)] = shot.mask.at<uint8_t>(i) > 0;
  f.parts.assign(f.silhouette.size(), -1);
  mshape::synth::mask_errors(f, o, shot.person_height, rng);
  cv::Mat out(shot.mask.size(), CV_8UC1);
  for (int i = 0; i < f.width * f.height; ++i)
    out.at<uint8_t>(i) = f.silhouette[size_t(i)] ? 255 : 0;
  return out;
}

using mshape::bench::quantiles;

}  // namespace

int bench_masks_main(const std::vector<std::string>& args) {
  mshape::Cli cli("bench masks",
                  "Embedded front end: person masks against the exact silhouettes of renders "
                  "(IoU and where the errors are), or the training's segmentation-error "
                  "augmentation on the same renders (--simulate).");
  int resolution = 0;
  bool sim = false;
  std::vector<std::string> mask_sets, front_end_sets;
  mshape::bench::RenderBenchOptions ro;
  ro.add_to(cli, "write the first 24 comparisons as PNGs");
  cli.add_option("--resolution", resolution,
                 "measure at the proxy's scale: the person's square box x 1.2 resampled to R x R "
                 "(default 0: the photo's pixels)");
  cli.add_flag("--simulate", sim, "measure synth::mask_errors on the exact masks instead");
  cli.add_option("--set-mask", mask_sets,
                 "with --simulate: one synth.augment.mask option, KEY=VALUE (repeatable)")
      ->type_name("KEY=VALUE");
  cli.add_option("--set-front-end", front_end_sets,
                 "one front_end option, KEY=VALUE (repeatable), e.g. "
                 "embedded.segmentation_model=selfie")
      ->type_name("KEY=VALUE");
  if (const int rc = mshape::bench::parse_args(cli, args, "bench masks"); rc >= 0) return rc;
  try {
    ro.check();
    MSHAPE_CHECK(sim || mask_sets.empty(), "--set-mask needs --simulate");
    MSHAPE_CHECK(!sim || front_end_sets.empty(), "--set-front-end and --simulate exclude each other");
    MSHAPE_CHECK(resolution == 0 || (resolution >= 16 && resolution <= 4096),
                 "--resolution must be 0 or in [16,4096], got ", resolution);
    ro.threads = mshape::set_num_threads(ro.threads);
    mshape::synth::MaskErrorOptions mask_options;
    if (sim) mshape::io::load_config(mask_options, "", mask_sets);
    mshape::body::BodyModelOptions bo;
    bo.model_path = ro.body_path;
    mshape::body::BodyModel body(bo);
    std::unique_ptr<mshape::proxy::ProxyFrontEnd> fe;
    if (!sim) {
      mshape::proxy::FrontEndOptions fo;
      fo.embedded.models_dir = ro.models;
      mshape::io::load_config(fo, "", front_end_sets);
      fo.check();
      // The masks do not depend on the proxy's encoding; the default one.
      fe = mshape::proxy::make_front_end(fo, mshape::encoding::ProxyEncoding{});
    }
    const mshape::synth::PoseSampler sampler;
    if (!ro.out_dir.empty()) std::filesystem::create_directories(ro.out_dir);
    Totals totals;
    int persons = 0;
    for (int i = 0; i < ro.images; ++i) {
      mshape::Rng rng(uint64_t(ro.seed), mshape::stream_id("bench_keypoints"), uint64_t(i));
      const mshape::bench::Shot shot = mshape::bench::make_shot(*body, sampler, ro.truncate, rng);
      cv::Mat predicted;
      if (sim) {
        mshape::Rng sim_rng(uint64_t(ro.seed), mshape::stream_id("bench_masks_simulate"),
                            uint64_t(i));
        predicted = simulate(shot, mask_options, sim_rng);
      } else {
        try {
          predicted = fe->process(shot.rgb, "render_" + std::to_string(i)).mask;
        } catch (const mshape::proxy::NoPersonError&) {
          continue;  // counted by persons < images
        }
      }
      ++persons;
      measure(
          shot, predicted, resolution, totals,
          !ro.out_dir.empty() && i < 24 ? ro.out_dir + "/mask_" + std::to_string(i) + ".png" : "");
    }
    std::printf("# machine: cores=%d threads=%d\n", mshape::hardware_threads(), ro.threads);
    std::printf("masks images=%d persons=%d source=%s\n", ro.images, persons,
                sim ? "simulated" : "front_end");
    std::vector<double> iou, shift;
    for (const auto& s : totals.images) {
      iou.push_back(s.iou);
      shift.push_back(s.shift);
    }
    const auto qi = quantiles(iou);
    std::printf("iou n=%zu p10=%.3f median=%.3f mean=%.3f p90=%.3f\n", iou.size(), qi.p10,
                qi.median, qi.mean, qi.p90);
    for (int c = 0; c < kClasses; ++c) {
      std::vector<double> e;
      int over = 0;
      for (const auto& s : totals.images) {
        e.push_back(s.error[size_t(c)]);
        over += s.error[size_t(c)] > 1.0;
      }
      const auto q = quantiles(e);
      std::printf("error class=%s mean=%.2f p90=%.2f images_over_1pct=%.3f\n", kClassNames[c],
                  q.mean, q.p90, e.empty() ? 0.0 : double(over) / double(e.size()));
    }
    const auto qs = quantiles(shift);
    std::printf("shift p10=%.4f median=%.4f p90=%.4f\n", qs.p10, qs.median, qs.p90);
    for (const auto& g : part_groups()) {
      const auto& t = totals.parts[g.name];
      std::printf("part name=%s missed=%.3f\n", g.name, t[1] ? double(t[0]) / double(t[1]) : 0.0);
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench masks: %s\n", e.what());
    return 1;
  }
}
