#pragma once
// The demo on a group of photos of one person (paper Figure 2): proxy per
// image, shape and pose distributions per image, the group's shape by
// probabilistic combination (Eqn. 4), per-vertex uncertainty from 100
// samples, tape measurements, and files + pictures + an index.html.
//
//   run_demo(inputs, out_dir, options, body, front_end, predict)
//
// Stages (each timed): decode -> front end (photo -> proxy) -> network (one call)
// -> refinement (options.refine) -> uncertainty (samples through the body
// model) -> outputs.
// Bad input never stops the group: an image that cannot be decoded, is too
// small, or in which the front end finds no person is skipped with a one-line
// warning naming it; the result says how many were usable.
//
// Before fusion each image's β Gaussian is tested against the product of the
// others (model::flag_outliers); flagged images are reported and, unless
// keep_outliers, left out of the fused shape (their own pictures are kept).
//
// Outputs in out_dir (all written atomically: temporary name + rename):
//   images/<stem>_proxy.png        the proxy (silhouette + heatmaps)
//   images/<stem>_mesh.png         the predicted (mean) posed mesh over the photo
//   images/<stem>_uncertainty.png  per-vertex uncertainty (mean distance of 100
//                                  samples from their mean), colour bar in cm
//   meshes/<stem>_posed.obj|.ply   the posed mesh (body frame, metres, γ applied)
//   shape_tpose.obj|.ply           the group's fused shape (PC) in the T-pose
//   shape_front.png, shape_side.png, shape_uncertainty.png
//   results.json                   every parameter, variance, camera, crop,
//                                  fit to the proxy (demo/fit.h), fused shape,
//                                  measurements, skipped images, timings
//   index.html                     all of it on one page, with the 3D viewer
//   viewer/                        the viewer's scripts and meshes (demo/viewer.h)
// With refinement on, also (the same pictures and files of the refined answer):
//   images/<stem>_refined_mesh.png, images/<stem>_refined_uncertainty.png
//   meshes/<stem>_refined.obj|.ply, shape_tpose_refined.obj|.ply,
//   shape_refined_front.png
//   results.json: images[i].refined {status, reason, pose_mean, pose_var,
//                 shape_mean, shape_var, global_orient, global_rotmat, camera,
//                 fit, fit_before, ...} and a top-level "refined" block

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "body/body_model.h"
#include "body/measure.h"
#include "core/options.h"
#include "encoding/proxy.h"
#include "demo/fit.h"
#include "demo/inputs.h"
#include "demo/viewer.h"
#include "model/combine.h"
#include "model/head.h"
#include "refine/refine.h"

namespace mshape::demo {

// How a group's shapes are fused (DemoOptions::combine): pc, mean or pc_prior,
// model::ShapeCombination (model/combine.h); pc_prior uses the model file's
// shape_prior_var.
using Combine = model::ShapeCombination;

struct DemoOptions {
  ImageInputOptions images;
  int uncertainty_samples = 100;  // paper supplementary: 100 samples
  double uncertainty_max_cm = 0;  // colour-bar top; 0 = automatic (per picture)
  int max_output_side = 1024;     // photo-sized pictures are downscaled to this longer side
  int view_size = 512;            // front / side renders of the fused shape, pixels
  double overlay_opacity = 0.7;   // mesh over the photo
  double height_cm = 0;           // subject's height for the tape measurements (0: unscaled)
  int64_t seed = 0;               // uncertainty sampling
  Combine combine = Combine::kPc;  // group shape: pc, mean or pc_prior (above)
  // Outlier views (model::flag_outliers): an image whose β Gaussian fails the
  // χ² test against the leave-one-out product of the others is flagged and
  // left out of the fused shape, unless keep_outliers. The threshold is a χ²
  // value: 29.59 is χ²_10's upper 0.1 % quantile (10 = num_betas); on the
  // default checkpoint's predictions for one-body groups no image reaches
  // 12 (docs/demo.md, "Outlier views").
  double outlier_threshold = 29.59;
  bool keep_outliers = false;
  // Test-time refinement (refine/refine.h): every image's θ, γ and camera and
  // the group's β fitted to the front end's joints and silhouette under the
  // network's distributions as prior. The fused images share one β; an
  // outlier image is refined on its own. Off: the network's answer only
  // (the outputs are then exactly those of the demo without refinement).
  bool refine = true;
  refine::RefineOptions refinement;
  // The photos' camera for the refinement (0: unknown, the weak-perspective
  // fit, the default). > 0: the 35 mm-equivalent focal length of every photo
  // of the run (f = focal_35mm / 36 × the photo's longer side, in pixels;
  // principal point at the photo's centre), e.g. EXIF's
  // FocalLengthIn35mmFilm. The refined fit then goes through that pinhole,
  // and so do its fit measure and overlay. A guess should err long: twice
  // the true focal length costs little, half of it loses the shape gain
  // (docs/refinement.md "A known camera").
  double focal_35mm = 0;
  // Each photo's own focal length from its EXIF FocalLengthIn35mmFilm (JPEG;
  // io/exif.h), where it has one: that photo is refined through its pinhole
  // as with focal_35mm. A photo without it falls back to focal_35mm (0: weak
  // perspective) and its log line says so. results.json gives each image's
  // `focal_35mm` and `focal_source` (exif, option or none).
  bool focal_from_exif = false;
  ViewerOptions viewer;  // the 3D viewer in index.html (demo/viewer.h)
  void visit(OptionsVisitor& v) {
    v.field("images", images);
    v.field("uncertainty_samples", uncertainty_samples);
    v.field("uncertainty_max_cm", uncertainty_max_cm);
    v.field("max_output_side", max_output_side);
    v.field("view_size", view_size);
    v.field("overlay_opacity", overlay_opacity);
    v.field("height_cm", height_cm);
    v.field("seed", seed);
    v.field("combine", combine);
    v.field("outlier_threshold", outlier_threshold);
    v.field("keep_outliers", keep_outliers);
    v.field("refine", refine);
    v.field("refinement", refinement);
    v.field("focal_35mm", focal_35mm);
    v.field("focal_from_exif", focal_from_exif);
    v.field("viewer", viewer);
  }
  void check() const;
};

// Photo (CV_8UC3 RGB) -> proxy at the network's resolution. Returns false with
// a one-line reason (e.g. "no person found") to skip the image. `path` names
// the image (for sidecar files and messages).
using ProxyFn = std::function<bool(const cv::Mat& rgb, const std::string& path,
                                   encoding::Proxy* out, std::string* why)>;
// Proxies [N,18,R,R] float32 CPU of every usable image, in one call -> the
// network's prediction, N rows (any device; the demo moves it to the CPU).
// The predictor batches as it needs (pipeline::Predictor: predictor.batch_size).
using PredictFn = std::function<model::Prediction(const at::Tensor& proxies)>;

struct StageTimes {
  double decode = 0, front_end = 0, network = 0, refine = 0, uncertainty = 0, outputs = 0;  // s
  double total() const { return decode + front_end + network + refine + uncertainty + outputs; }
};

struct DemoResult {
  int inputs = 0;                                            // candidate files
  int usable = 0;                                            // images predicted
  std::vector<std::pair<std::string, std::string>> skipped;  // (path, one-line reason)
  StageTimes times;
  double wall_seconds = 0;
  body::TapeMeasurements measurements;
  std::vector<float> fused_shape_mean, fused_shape_var;  // [10]
  std::vector<std::string> outliers;  // paths flagged by the outlier test (usable order)
  std::vector<double> outlier_chi2;   // [usable] each image's χ² (NaN for a single image)
  int fused = 0;                      // images in the fused shape
  bool inconsistent = false;          // kept images still disagree (e.g. a pair)
  // How well each prediction fits its own proxy (demo/fit.h), [usable] in
  // usable order, and the group's means.
  std::vector<FitMeasure> fit;
  FitMeasure fit_mean;
  // After refinement (options.refine): the fit of each refined mesh (the
  // network's where an image kept it), their means, each image's status and
  // the refined fused shape (the fused images' shared β and its posterior
  // variance). Empty when refinement is off.
  std::vector<FitMeasure> refined_fit;
  FitMeasure refined_fit_mean;
  std::vector<refine::ImageReport> refine_reports;
  std::vector<float> refined_shape_mean, refined_shape_var;  // [10]
  int refine_steps = 0;
  std::string out_dir;
  // One-line per-stage summary, e.g. "4 images in 2.1 s (1.9 images/s): decode 0.05 s, ...".
  std::string timing_summary() const;
};

// Runs the whole demo. `inputs` are folders and/or files (list_inputs). `body`
// is the body model the network was trained with (float32, CPU). Never throws
// for a bad image; throws mshape::Error for bad options or an unwritable
// out_dir. `header` is shown at the top of index.html (e.g. the checkpoint).
// `shape_prior_var` is the network's training prior on β (the model file's
// ModelInfo::shape_prior_var), needed by combine = pc_prior only (0: unknown,
// then pc_prior is refused in one line).
DemoResult run_demo(const std::vector<std::string>& inputs, const std::string& out_dir,
                    const DemoOptions& options, body::BodyModelImpl& body, const ProxyFn& front_end,
                    const PredictFn& predict, const std::string& header = "",
                    double shape_prior_var = 0);

// 0 when at least one image was usable, else 1 (the app's exit status).
inline int exit_code(const DemoResult& r) { return r.usable > 0 ? 0 : 1; }

}  // namespace mshape::demo
