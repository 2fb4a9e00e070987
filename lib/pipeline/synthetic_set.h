#pragma once
// The paper's synthetic evaluation set (Sec. 4 "Evaluation datasets",
// Table 1): num_bodies bodies with β ~ N(0, shape_var I), each seen in 4
// views whose global orientation makes the camera face the body's front,
// back, left and right side (yaw 0, π, −π/2, +π/2 about the vertical axis of
// the body frame, render/camera.h), each view with its own sampled body pose
// and camera translation, and each view rendered twice: clean (no vertex
// noise, no crop, no corruption; ω from the in-frame and silhouette rules)
// and corrupted (the training augmentations of lib/synth: 3D vertex noise,
// the training crops when crop_corrupted, then synth::augment's occlusions,
// joint removal, noise and L/R swaps). With synth.framing.enabled both
// variants are first framed as the front end frames a photo (the clean mesh's
// person box x bbox_scale with the framing jitter, synth::person_box_camera,
// as the training generator does); off (default), the camera draw frames them.
//
// Deterministic: view v of body b draws from Rng(seed', "synthetic_set/view",
// 4b + v) and β from Rng(seed', "synthetic_set/body", b), seed' =
// derive_seed(synth.seed, "synthetic_eval_set"), so the set is a pure function
// of (options, body model) and disjoint from the training streams.
//
// On-disk layout (docs/data.md "Synthetic evaluation set"), M bodies, 4
// views, variant 0 = clean, 1 = corrupted, R = stored resolution:
//   meta.json        format "mshape-synthetic-eval-v1", num_bodies, resolution,
//                    views, yaw, seed, body_model, num_vertices, options_hash
//   generation.yaml  resolved SyntheticSetOptions
//   labels.npz       betas [M,NB] f32; poses [M,4,72] f32 (γ body frame, then θ);
//                    cam_t [M,4,3] f32 metres; camera [M,4,2,4] f32 (fx,fy,cx,cy) px;
//                    joints2d [M,4,2,17,2] f32 px (the joints drawn into the
//                    heatmaps: noised/swapped when corrupted); visibility
//                    [M,4,2,17] u8 (drawn or not); target_joints2d, target_visibility
//                    (targets, as the trainer's); crop_mode [M,4] i32 (0/1/2)
//   silhouettes.npz  clean, corrupted: [M,4,R,R/8] u8, rows bit-packed MSB first
//                    (numpy.packbits(axis=-1)), deflated
// Proxies are rebuilt at read time at any resolution (make_proxies).

#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "body/body_model.h"
#include "core/options.h"
#include "synth/generator.h"

namespace mshape::pipeline {

constexpr const char* kSyntheticSetFormat = "mshape-synthetic-eval-v1";
constexpr int kNumViews = 4;
extern const char* const kViewNames[kNumViews];  // front, back, left, right
extern const double kViewYaw[kNumViews];         // 0, π, −π/2, +π/2

struct SyntheticSetOptions {
  int num_bodies = 1000;
  bool crop_corrupted = true;   // corrupted views also get the training crops (synth.crop)
  double view_pitch_std = 0.0;  // radians, N(0, std²) lean added to each view (paper: none)
  double view_roll_std = 0.0;
  int threads = 0;  // rendering threads (0 = all cores)
  // Stored resolution (synth.resolution, a multiple of 8), β variance, pose
  // source, camera, crops, augmentations and vertex noise of the training
  // generator (heatmap fields unused: heatmaps are drawn at read time).
  synth::SynthOptions synth;
  void visit(OptionsVisitor& v) {
    v.field("num_bodies", num_bodies);
    v.field("crop_corrupted", crop_corrupted);
    v.field("view_pitch_std", view_pitch_std);
    v.field("view_roll_std", view_roll_std);
    v.field("threads", threads);
    v.field("synth", synth);
  }
  void check() const;
};

// Writes the set into `dir` (created; files written atomically). `body`:
// float32 CPU body model with COCO joints.
void write_synthetic_set(const std::string& dir, const SyntheticSetOptions& options,
                         body::BodyModel& body, const std::string& body_model_name = "");

struct SyntheticSet {
  std::string dir;
  int num_bodies = 0;
  int resolution = 0;
  std::string body_model;
  int64_t num_vertices = 0;
  at::Tensor betas, poses, cam_t, camera, joints2d, visibility, target_joints2d, target_visibility,
      crop_mode;              // as in labels.npz
  at::Tensor silhouettes[2];  // [M,4,R,R/8] uint8, clean / corrupted
  int64_t num_images() const { return int64_t(num_bodies) * kNumViews; }
};

// Loads and validates the three files; a missing file is a one-line error
// naming it and saying how the set is made (eval --dataset synthetic writes it).
SyntheticSet load_synthetic_set(const std::string& dir);

// Proxies [count,18,R,R] float32 of images [first, first+count) (image i =
// body i/4, view i%4) of `variant` (0 clean, 1 corrupted): the stored
// silhouette resampled to R (bilinear on the 0/1 mask, threshold 0.5; the
// identity at the stored resolution) or, with supersample > 1, to
// R·supersample and area-averaged to R (encoding::make_proxy; when the
// stored resolution is R·supersample, e.g. 256 = 64·4, this is exactly the
// generator's soft silhouette), the stored joints scaled by R/stored and
// drawn with encoding::draw_proxy (σ = heatmap_sigma·R/256), joints not
// drawn at generation time stay zero — so at the stored resolution the
// proxies are the generator's to the bit. R, σ, truncation and supersampling
// are `encoding`'s (the model's: ModelInfo::encoding).
at::Tensor make_synthetic_proxies(const SyntheticSet& set, int variant, int64_t first,
                                  int64_t count, const encoding::ProxyEncoding& encoding);

// Unpacked silhouette of one image, [R*R] 0/1.
std::vector<uint8_t> synthetic_silhouette(const SyntheticSet& set, int variant, int64_t image);

}  // namespace mshape::pipeline
