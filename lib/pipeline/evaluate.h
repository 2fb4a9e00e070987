#pragma once
// Evaluation of a trained model on the paper's three benchmarks (Sec. 4-5),
// the logic behind `eval --dataset ssp3d|3dpw|synthetic` (apps/eval.cpp):
//
//  synthetic  Table 1 on the synthetic set (pipeline/synthetic_set.h; written
//             into data_root first if it is not there): PVE-T-SC of single
//             inputs, quadruplets (PC and Mean), pairs front+left / back+right
//             and front+back / left+right (PC and Mean), clean and corrupted;
//             plus calibration of the predicted Gaussians (fraction of true
//             β and θ inside μ ± σ and μ ± 2σ, reliability diagram).
//  ssp3d      Tables 2/4: PVE-T-SC for groups of at most N = group_sizes
//             images per subject (seeded per-subject shuffles,
//             data::make_eval_groups), PC and Mean; PVE-PA of single images
//             (supplementary Table 6). Proxies: see `proxies` below.
//  3dpw       Table 5: 14-joint MPJPE-SC and MPJPE-PA (H36M regressor, a user
//             file). Proxies: see `proxies` below.
//
// Proxies (EvalOptions::proxies) on ssp3d and 3dpw:
//   detector  (default; the protocol of the paper's headline SSP-3D and 3DPW
//             figures) the front end (front_end.*: embedded MoveNet + selfie
//             segmentation, or files) runs on the dataset's images. The
//             labelled person is picked by the dataset's own box: the front
//             end sees the square of side tight box x detector_context centred
//             on it (SSP-3D: bbox_centres / bbox_whs; 3DPW: SPIN's center and
//             200·scale / 1.2; the files front end, whose keypoints and masks
//             are in the photo's pixels, gets the whole photo). An image in
//             which it finds no person is scored with an all-zero proxy (the
//             network sees nothing) and listed under detector_failures, so N
//             never silently shrinks.
//   dataset   SSP-3D: the dataset's silhouettes and joints2D (data/proxy.h);
//             3DPW: the ground-truth mesh's silhouette rendered with a camera
//             fitted to the npz's 2D joints, and heatmaps of those joints
//             (part / openpose keys; SPIN's 3dpw_test.npz has none). These are
//             the paper's "GT" / "GT synthetic" inputs (supplementary Table 6).
// The table header names the protocol used.
//
// Body model guard: SSP-3D and 3DPW labels are SMPL parameters. Unless
// allow_body_model_mismatch, a network whose body model is not a 6890-vertex
// SMPL model is refused with one line saying what to pass.
//
// Ground truth: PVE-T-SC and MPJPE compare the prediction posed with the
// neutral body model (body_model) to the ground truth from that same model
// (gender = "neutral") or from the subject's gendered model (gender =
// "gendered": body_model_male / body_model_female, as the successor's
// evaluation code and the 3DPW protocol do). gender = "auto" (default) is
// gendered when both gendered files are given, neutral otherwise; the outputs
// name the choice (results.json "ground_truth"). Synthetic bodies are always
// from body_model.
//
// Group errors per sample: in SSP-3D every image is scored with the shape of
// the group it belongs to, and the table reports the mean over images (for
// N = 1 this is the single-image error); group means are in results.json too.
//
// Code: one evaluator per benchmark (pipeline/evaluator.h: eval_synthetic,
// eval_ssp3d, eval_pw3d), one report writer (pipeline/eval_report.h), the
// published figures in one table (pipeline/paper_figures.h); this file's
// run_evaluation picks the evaluator and runs it.
//
// Outputs in out_dir (all written atomically): results.md and results.json
// (tables in the paper's layout with the paper's figures beside ours),
// per_sample.csv, groups.csv (synthetic, ssp3d), sorted_errors.png (paper
// Fig. 5), reliability.png (synthetic), config.yaml (resolved options),
// log.txt.

#include <cstdint>
#include <string>
#include <vector>

#include "core/options.h"
#include "core/runtime.h"
#include "data/pw3d.h"
#include "data/ssp3d.h"
#include "io/json_file.h"
#include "pipeline/distribution_predictor.h"
#include "pipeline/predictor.h"
#include "pipeline/synthetic_set.h"
#include "proxy/front_end.h"
#include "refine/refine.h"

namespace mshape::pipeline {

constexpr const char* kDefaultSyntheticRoot = "data/generated/synthetic_eval";

// The benchmark evaluated (above).
enum class EvalDataset { kSynthetic, kSsp3d, k3dpw };
MSHAPE_ENUM_NAMES(EvalDataset, {EvalDataset::kSynthetic, "synthetic"},
                  {EvalDataset::kSsp3d, "ssp3d"}, {EvalDataset::k3dpw, "3dpw"})

// Ground-truth bodies (above "Ground truth").
enum class GroundTruthGender { kAuto, kNeutral, kGendered };
MSHAPE_ENUM_NAMES(GroundTruthGender, {GroundTruthGender::kAuto, "auto"},
                  {GroundTruthGender::kNeutral, "neutral"}, {GroundTruthGender::kGendered, "gendered"})

// Inputs on ssp3d / 3dpw (above "Proxies").
enum class EvalProxies { kDetector, kDataset };
MSHAPE_ENUM_NAMES(EvalProxies, {EvalProxies::kDetector, "detector"},
                  {EvalProxies::kDataset, "dataset"})

struct Ssp3dEvalOptions {
  data::Ssp3dGrouping grouping = data::Ssp3dGrouping::kShapes;  // subjects (data/ssp3d.h)
  std::vector<int> group_sizes = {1, 2, 3, 4, 5};  // max group sizes N (Table 2)
  uint64_t group_seed = 0;                         // seed of the per-subject shuffles
  int num_shuffles = 1;                            // > 1: mean (and std) over seeds group_seed + s
  double bbox_scale = 1.2;                         // crop side = bbox_whs * bbox_scale
  double joint_threshold = 0.025;                  // paper's t
  void visit(OptionsVisitor& v) {
    v.field("grouping", grouping);
    v.field("group_sizes", group_sizes);
    v.field("group_seed", group_seed);
    v.field("num_shuffles", num_shuffles);
    v.field("bbox_scale", bbox_scale);
    v.field("joint_threshold", joint_threshold);
  }
  void check() const;
};

struct Pw3dEvalOptions {
  std::string npz;  // SPIN-style npz; "" = <data_root>/3dpw_test.npz
  std::string regressor = "data/J_regressor_h36m.npy";  // [17,V] H36M regressor (user file)
  data::Pw3dJoints2d joints2d = data::Pw3dJoints2d::kAuto;  // auto, part or openpose (data/pw3d.h)
  bool check_files = false;       // require every image (always on with proxies = detector)
  double focal_length = 5000.0;   // px at a 224² crop (SPIN's), scaled to the model resolution
  double joint_threshold = 0.025;
  void visit(OptionsVisitor& v) {
    v.field("npz", npz);
    v.field("regressor", regressor);
    v.field("joints2d", joints2d);
    v.field("check_files", check_files);
    v.field("focal_length", focal_length);
    v.field("joint_threshold", joint_threshold);
  }
  void check() const;
};

struct EvalOptions {
  RuntimeOptions runtime;
  EvalDataset dataset = EvalDataset::kSynthetic;
  std::string data_root;              // dataset folder ("" = kDefaultSyntheticRoot for synthetic)
  std::string checkpoint = kDefaultCheckpoint;  // model file, trainer checkpoint or run folder
  std::string body_model;       // neutral body model of the predictions; "" = the model's own
  GroundTruthGender gender = GroundTruthGender::kAuto;  // ground-truth bodies
  std::string body_model_male;     // gendered ground truth (gender = gendered)
  std::string body_model_female;
  PredictorOptions predictor;
  int64_t max_samples = 0;                 // > 0: only the first samples (bodies for synthetic)
  std::vector<double> calibration_levels;  // reliability diagram levels; empty = default
  // Synthetic set: θ's coverage is also given apart for the dimensions whose
  // true spread over the set is >= this and < this (rad; 0 = no split). 0.06 is
  // the in-the-wild sampler's spread floor (synth/pose.h, PoseSamplerOptions::min_std).
  double calibration_varied_std = 0.06;
  SyntheticSetOptions synthetic;
  Ssp3dEvalOptions ssp3d;
  Pw3dEvalOptions pw3d;
  EvalProxies proxies = EvalProxies::kDetector;  // ssp3d / 3dpw inputs (above)
  double detector_context = 1.6;     // detector sees tight box side x this around the box
  // proxies = detector: the front end. Its proxy resolution, heatmap σ and
  // supersampling always come from the model file (ModelInfo::encoding).
  proxy::FrontEndOptions front_end;
  bool allow_body_model_mismatch = false;  // score SMPL labels with a non-SMPL network anyway
  // Test-time refinement of every prediction (refine/refine.h) before it is
  // scored, each image on its own (its own β; groups are then combined from
  // the refined Gaussians as usual). The 2D evidence: on the synthetic set
  // the proxies' own heatmap maxima and silhouettes, through each image's
  // true camera (refine_known_camera); on SSP-3D and 3DPW the proxies' kept
  // joints (confidence-weighted) and silhouettes, as in the demo, through
  // the weak-perspective camera (the datasets' cameras are not used).
  bool refine = false;
  // refine::evaluation_preset() (refine.h: the demo's defaults but w_β 1 and
  // the tempered second fit, chosen on the synthetic set). The same on every
  // dataset; on photos (the real datasets with proxies = detector) the demo's
  // settings measured better:
  // --set refinement.shape_prior_weight=10 --set refinement.noise_reference=0.
  refine::RefineOptions refinement = refine::evaluation_preset();
  // Synthetic set, with refine: each image's true camera (the set's focal length and
  // principal point, labels.npz `camera`) goes to the refinement as
  // refine::Target::focal / principal, a pinhole fit; false: the
  // weak-perspective fit the demo makes on photos, whose camera is unknown.
  bool refine_known_camera = true;
  // With refine_known_camera: the true focal length is multiplied by this
  // before it goes to the refinement (1: the true camera; the principal
  // point stays true). A stand-in for a photo's assumed focal length: what
  // a wrong guess costs (docs/refinement.md "A known camera"). > 0.
  double refine_focal_scale = 1.0;
  void visit(OptionsVisitor& v) {
    v.field("runtime", runtime);
    v.field("dataset", dataset);
    v.field("data_root", data_root);
    v.field("checkpoint", checkpoint);
    v.field("body_model", body_model);
    v.field("gender", gender);
    v.field("body_model_male", body_model_male);
    v.field("body_model_female", body_model_female);
    v.field("predictor", predictor);
    v.field("max_samples", max_samples);
    v.field("calibration_levels", calibration_levels);
    v.field("calibration_varied_std", calibration_varied_std);
    v.field("synthetic", synthetic);
    v.field("ssp3d", ssp3d);
    v.field("pw3d", pw3d);
    v.field("proxies", proxies);
    v.field("detector_context", detector_context);
    v.field("front_end", front_end);
    v.field("allow_body_model_mismatch", allow_body_model_mismatch);
    v.field("refine", refine);
    v.field("refinement", refinement);
    v.field("refine_known_camera", refine_known_camera);
    v.field("refine_focal_scale", refine_focal_scale);
  }
  void check() const;
};

struct EvalResult {
  nlohmann::json results;  // what results.json holds
  std::string markdown;  // what results.md holds
  std::string out_dir;
};

// Runs the evaluation of options.dataset with the model of
// options.checkpoint (Predictor::from_checkpoint) and writes the outputs into
// out_dir. Throws mshape::Error (one line) on a missing model, dataset file
// or regressor, naming the file and where it comes from.
EvalResult run_evaluation(const EvalOptions& options, const std::string& out_dir);
// The same with any predictor behind the seam (pipeline/distribution_predictor.h),
// e.g. an oracle in a test; options.checkpoint, body_model and predictor are
// not read.
EvalResult run_evaluation(const EvalOptions& options, const std::string& out_dir,
                          DistributionPredictor& predictor);

}  // namespace mshape::pipeline
