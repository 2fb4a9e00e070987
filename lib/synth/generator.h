#pragma once
// Synthetic training data: the paper's generator (main text "Synthetic data
// generation", supplementary Tables "augmentations" and "hyperparameters"),
// and a prefetching producer that feeds training batches.
//
// Per sample i (all randomness from Rng(seed, "synth", i), so a sample is a
// pure function of (options, body model, seed, i) — same bits on every run and
// for any thread or worker count):
//   1. β ~ N(0, shape_var I); pose θ (69) and global orientation γ (3) from
//      the pose source (built-in sampler or an npz of SMPL poses);
//   2. body forward (BodyModel layer, float32, no grad; batched);
//   3. 3D vertex noise U(±vertex_noise) per coordinate (rendering only);
//   4. camera: the body is put in front of the camera by render/camera.h's
//      convention (p_cam = diag(1,-1,-1) p_body + t), t ~ N(t_mean,
//      diag(t_var)) (variances, as the paper's table) with t_z >= min_depth;
//      focal focal_length * resolution / 256 px, principal point at the
//      centre; then with probability crop_prob a zoom and shift (body parts
//      leave the frame), or with probability extreme_crop_prob a strong zoom
//      centred on a random COCO joint (extreme crops);
//      (with synth.framing, step 4 first frames the image by the person's
//      box x bbox_scale, the front end's rule, encoding/framing.h);
//   5. render silhouette and part labels (24 parts, the model's part_labels
//      or argmax of its skinning weights); project the COCO-17 joints;
//   6. augmentations and visibility ω (synth/augment.h);
//   7. proxy [18,H,W]: silhouette + 17 Gaussian heatmaps (σ = heatmap_sigma
//      * resolution / 256 px), invisible joints' heatmaps zero.
// Targets: θ [69], β [NB], γ [3] (axis-angle in the body frame; the camera
// relation is the fixed diag(1,-1,-1)), J2D [17,2] normalised as 2j/W − 1
// (unnoised, unswapped), ω [17].

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <ATen/core/Tensor.h>

#include "body/body_model.h"
#include "core/options.h"
#include "render/camera.h"
#include "encoding/encoding.h"
#include "encoding/framing.h"
#include "synth/augment.h"
#include "synth/pose.h"

namespace mshape::synth {

struct CameraSamplingOptions {
  std::vector<double> t_mean = {0.0, -0.2, 2.5};   // metres, camera frame
  std::vector<double> t_var = {0.05, 0.05, 0.25};  // metres² (variances, paper's table)
  double min_depth = 1.0;                          // metres; t_z is clamped up to this
  double focal_length = 300.0;                     // pixels at 256², scaled with the resolution
  void visit(OptionsVisitor& v);
  void check() const;
};

// Crops and out-of-frame bodies (the paper: "significantly increased
// severity" over STRAPS; the values are this project's, see
// docs/synthetic_data.md).
struct CropOptions {
  double crop_prob = 0.3;      // zoom + shift so parts leave the frame
  double crop_zoom_min = 1.0;  // focal multiplier
  double crop_zoom_max = 1.6;
  double crop_shift = 0.25;        // principal point shift, U(±) x image size
  double extreme_crop_prob = 0.1;  // strong zoom on a random COCO joint
  double extreme_zoom_min = 1.6;
  double extreme_zoom_max = 3.0;
  double extreme_jitter = 0.1;  // joint placed at centre + U(±) x image size
  void visit(OptionsVisitor& v);
  void check() const;
};

// Framing by the person's box (issue #14 point 4; *ours*, the successor's
// recipe): the camera draw's R x R image (focal focal_length * R / 256,
// principal point at the centre), extended to hold the whole body, is
// rendered once; its silhouette and the projected COCO joints give the
// person's box, and the proxy is the square of side max(w, h) x (bbox_scale
// + U(±scale_jitter)) around it, centre shifted by U(±centre_jitter) crop
// pixels (at 256², scaled), by encoding::person_crop, the front end's own rule
// (proxy/front_end.cpp build_proxy, step 5). The paper's crops (CropOptions:
// zoom/shift about the image centre, extreme crops) and the occlusion
// augmentations then act on this framed camera. Off (default): the camera
// draw alone frames the proxy, as the paper and the committed checkpoint.
struct FramingOptions {
  bool enabled = false;
  double bbox_scale = 1.2;     // as front_end.proxy.bbox_scale (STRAPS / successor)
  double scale_jitter = 0.2;   // bbox_scale + U(±), per sample (successor: ±0.2)
  double centre_jitter = 5.0;  // crop pixels at 256², U(±) per axis (successor: ±5 px)
  void visit(OptionsVisitor& v);
  void check() const;
};

// Where θ and γ come from (SynthOptions::pose_source).
enum class PoseSourceKind { kSampler, kNpz };
MSHAPE_ENUM_NAMES(PoseSourceKind, {PoseSourceKind::kSampler, "sampler"}, {PoseSourceKind::kNpz, "npz"})

struct SynthOptions {
  uint64_t seed = 0;
  // The proxies' encoding (encoding/encoding.h), keys flattened into synth.:
  // synth.resolution (paper: 256), synth.heatmap_sigma (px at 256²),
  // synth.heatmap_truncate, synth.supersample. With supersample > 1 the
  // silhouette is rendered at supersample² samples per pixel and channel 0
  // is the covered fraction, which keeps the sub-pixel outline at low
  // resolution (at 64² a pixel is ~3.5 cm of body, more than most shape
  // differences). A trained network's model file stores this struct.
  encoding::ProxyEncoding encoding;
  int num_betas = 10;
  double shape_var = 2.25;              // β ~ N(0, shape_var I) (paper's table)
  double vertex_noise = 0.01;           // metres, uniform ± per coordinate (paper: ±10 mm)
  PoseSourceKind pose_source = PoseSourceKind::kSampler;  // sampler (built-in) or npz
  PoseSamplerOptions pose_sampler;
  NpzPoseOptions pose_npz;
  CameraSamplingOptions camera;
  CropOptions crop;
  FramingOptions framing;
  AugmentOptions augment;
  void visit(OptionsVisitor& v);
  void check() const;
};

// The options of clean samples (the trainer's clean validation set; the
// clean variant of pipeline/synthetic_set.h): `o` without 3D vertex noise,
// crops and proxy augmentations (segmentation errors and self-hidden joints
// in the input included), so ω comes from the in-frame and silhouette
// rules only. Sample i of a generator with clean_options(o) has the β, pose
// and camera translation of sample i with `o` (those draws come first in the
// sample's stream); only the corruptions differ.
SynthOptions clean_options(SynthOptions o);

// A batch of training samples, CPU tensors.
struct SynthBatch {
  int64_t first_index = 0;   // sample index of row 0 (row b is first_index + b)
  at::Tensor proxy;          // [B,18,H,W] float32: silhouette, 17 COCO heatmaps
  at::Tensor pose;           // [B,69] float32 axis-angle, joints 1..23 (θ)
  at::Tensor betas;          // [B,NB] float32 (β)
  at::Tensor global_orient;  // [B,3] float32 axis-angle, body frame (γ)
  at::Tensor joints2d;       // [B,17,2] float32 targets, 2j/W − 1 in [−1,1] when in frame
  at::Tensor visibility;     // [B,17] float32 0/1 (ω)
  at::Tensor cam_t;          // [B,3] float32 metres, body translation in the camera frame
  at::Tensor camera;         // [B,4] float32 (fx, fy, cx, cy) pixels
  int64_t size() const { return proxy.defined() ? proxy.size(0) : 0; }
};

// Everything about one sample (for tests, previews and debugging).
struct SampleRecord {
  int64_t index = 0;
  SampleFrame frame;                      // silhouette/parts after corruption, joints, ω
  std::vector<uint8_t> clean_silhouette;  // as rendered, before occlusions
  std::vector<float> proxy;               // [18*H*W]
  std::array<float, kPoseDim> pose{};     // γ then θ
  std::vector<float> betas;               // [NB]
  render::Camera camera;
  double cam_t[3] = {0, 0, 0};
  int crop_mode = 0;  // 0 none, 1 crop, 2 extreme crop
  // synth.framing: the person-box crop from the camera draw's R x R image
  // (pixels) to the framed one, before the paper's crops; identity (scale 1,
  // offset 0) when framing is off or the body is not in front of the camera.
  encoding::CropTransform framing;
};

class ProxyPool;  // generator.cpp

class SynthGenerator {
 public:
  // `model` is used read-only (float32 CPU copy made if needed); the pose
  // source is built from options (pose_source / pose_npz).
  SynthGenerator(SynthOptions options, body::BodyModel model);
  SynthGenerator(SynthOptions options, body::BodyModel model,
                 std::shared_ptr<const PoseSource> poses);

  // Samples [first, first + count). Per-sample work (render, augment) runs on
  // `num_threads` threads; the body forward runs batched once.
  SynthBatch generate(int64_t first, int64_t count, int num_threads = 1) const;
  std::vector<SampleRecord> generate_records(int64_t first, int64_t count,
                                             int num_threads = 1) const;

  const SynthOptions& options() const { return opt_; }
  const PoseSource& pose_source() const { return *poses_; }
  int64_t num_vertices() const { return num_vertices_; }
  int64_t num_faces() const { return int64_t(faces_.size() / 3); }

 private:
  void run(int64_t first, int64_t count, int num_threads, SynthBatch* batch,
           std::vector<SampleRecord>* records) const;

  SynthOptions opt_;
  // forward() is not const in the layer's API but does not change the module;
  // concurrent no-grad forwards from several workers are safe.
  mutable body::BodyModel model_;
  std::shared_ptr<const PoseSource> poses_;
  int64_t num_vertices_ = 0;
  std::vector<int32_t> faces_;        // [F,3]
  std::vector<int32_t> face_labels_;  // [F] part per face
  std::shared_ptr<ProxyPool> pool_;   // recycled batch proxy buffers
};

struct ProducerOptions {
  int batch_size = 32;
  int num_workers = 1;       // worker threads, each making whole batches
  int prefetch = 4;          // batches made ahead of the consumer (bounded queue)
  int64_t first_batch = 0;   // batch b holds samples [b*B, (b+1)*B)
  int64_t num_batches = -1;  // < 0: endless
  // Workers copy each batch's tensors into page-locked host memory (needs a
  // CUDA build and device), so the consumer's uploads can be asynchronous.
  bool pin_memory = false;
  void visit(OptionsVisitor& v);
  void check() const;
};

// Prefetching producer: workers make batches first_batch, first_batch+1, ...
// ahead of the consumer; next() hands them out in order. A worker's exception
// is rethrown by next(). The destructor (or stop()) ends the workers cleanly.
// Batch contents are independent of num_workers (each batch is one
// generate(b*B, B) call).
class SynthProducer {
 public:
  SynthProducer(std::shared_ptr<const SynthGenerator> generator, ProducerOptions options);
  ~SynthProducer();
  SynthProducer(const SynthProducer&) = delete;
  SynthProducer& operator=(const SynthProducer&) = delete;

  // Next batch in order; false when num_batches have been delivered.
  bool next(SynthBatch& out);
  void stop();

 private:
  void worker();

  std::shared_ptr<const SynthGenerator> gen_;
  ProducerOptions opt_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::map<int64_t, SynthBatch> ready_;
  int64_t next_claim_ = 0;    // next batch (offset from first_batch) to make
  int64_t next_deliver_ = 0;  // next batch to hand out
  bool stopping_ = false;
  std::exception_ptr error_;
  std::vector<std::thread> workers_;
};

}  // namespace mshape::synth
