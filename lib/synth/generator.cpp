#include "synth/generator.h"

#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <spdlog/spdlog.h>

#include "core/error.h"
#include "core/random.h"
#include "render/rasterizer.h"
#include "render/shading.h"
#include "synth/camera_draw.h"

namespace mshape::synth {

// Recycles the batch proxy buffers ([B,18,H,W] float32, 150 MB at B=32,
// 256^2). Fresh allocations that large are mmap'ed and page-fault on first
// touch, which cost more than generating the data; a returned buffer stays
// mapped. At most kMaxCachedBytes are kept.
class ProxyPool : public std::enable_shared_from_this<ProxyPool> {
 public:
  static constexpr size_t kMaxCachedBytes = size_t(4) << 30;
  at::Tensor get(at::IntArrayRef sizes) {
    size_t n = 1;
    for (int64_t d : sizes) n *= size_t(d);
    const size_t bytes = n * sizeof(float);
    void* p = nullptr;
    {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = free_.find(bytes);
      if (it != free_.end() && !it->second.empty()) {
        p = it->second.back();
        it->second.pop_back();
        cached_ -= bytes;
      }
    }
    if (!p) {
      p = std::malloc(bytes);
      MSHAPE_CHECK(p != nullptr, "synth: out of memory allocating a ", bytes, "-byte batch");
    }
    std::weak_ptr<ProxyPool> self = shared_from_this();
    return torch::from_blob(
        p, sizes,
        [self, bytes](void* q) {
          if (auto pool = self.lock()) {
            pool->give_back(q, bytes);
          } else {
            std::free(q);
          }
        },
        torch::kFloat);
  }

 private:
  void give_back(void* p, size_t bytes) {
    std::lock_guard<std::mutex> lock(mu_);
    if (cached_ + bytes > kMaxCachedBytes) {
      std::free(p);
      return;
    }
    free_[bytes].push_back(p);
    cached_ += bytes;
  }

 public:
  ~ProxyPool() {
    for (auto& kv : free_)
      for (void* p : kv.second) std::free(p);
  }

 private:
  std::mutex mu_;
  std::map<size_t, std::vector<void*>> free_;
  size_t cached_ = 0;
};

namespace {

void check_prob(double p, const char* key) {
  MSHAPE_CHECK(p >= 0.0 && p <= 1.0, key, ": probability must be in [0,1], got ", p);
}

std::shared_ptr<const PoseSource> make_pose_source(const SynthOptions& o) {
  if (o.pose_source == PoseSourceKind::kNpz) return std::make_shared<NpzPoseSource>(o.pose_npz);
  return std::make_shared<PoseSampler>(o.pose_sampler);
}

}  // namespace

void CameraSamplingOptions::visit(OptionsVisitor& v) {
  v.field("t_mean", t_mean);
  v.field("t_var", t_var);
  v.field("min_depth", min_depth);
  v.field("focal_length", focal_length);
}

void CameraSamplingOptions::check() const {
  MSHAPE_CHECK(t_mean.size() == 3, "t_mean: expected 3 values, got ", t_mean.size());
  MSHAPE_CHECK(t_var.size() == 3, "t_var: expected 3 values, got ", t_var.size());
  for (double v : t_var) MSHAPE_CHECK(v >= 0, "t_var: variances must be >= 0");
  MSHAPE_CHECK(min_depth > 0.1, "min_depth: must be > 0.1 m, got ", min_depth);
  MSHAPE_CHECK(focal_length > 0, "focal_length: must be > 0, got ", focal_length);
}

void CropOptions::visit(OptionsVisitor& v) {
  v.field("crop_prob", crop_prob);
  v.field("crop_zoom_min", crop_zoom_min);
  v.field("crop_zoom_max", crop_zoom_max);
  v.field("crop_shift", crop_shift);
  v.field("extreme_crop_prob", extreme_crop_prob);
  v.field("extreme_zoom_min", extreme_zoom_min);
  v.field("extreme_zoom_max", extreme_zoom_max);
  v.field("extreme_jitter", extreme_jitter);
}

void CropOptions::check() const {
  check_prob(crop_prob, "crop_prob");
  check_prob(extreme_crop_prob, "extreme_crop_prob");
  MSHAPE_CHECK(crop_prob + extreme_crop_prob <= 1.0,
               "crop_prob + extreme_crop_prob must be <= 1");
  MSHAPE_CHECK(crop_zoom_min > 0 && crop_zoom_min <= crop_zoom_max,
               "need 0 < crop_zoom_min <= crop_zoom_max");
  MSHAPE_CHECK(extreme_zoom_min > 0 && extreme_zoom_min <= extreme_zoom_max,
               "need 0 < extreme_zoom_min <= extreme_zoom_max");
  MSHAPE_CHECK(crop_shift >= 0 && extreme_jitter >= 0,
               "crop_shift and extreme_jitter must be >= 0");
}

void FramingOptions::visit(OptionsVisitor& v) {
  v.field("enabled", enabled);
  v.field("bbox_scale", bbox_scale);
  v.field("scale_jitter", scale_jitter);
  v.field("centre_jitter", centre_jitter);
}

void FramingOptions::check() const {
  MSHAPE_CHECK(bbox_scale >= 0.5 && bbox_scale <= 4.0,
               "bbox_scale: must be in [0.5,4], got ", bbox_scale);
  MSHAPE_CHECK(scale_jitter >= 0 && scale_jitter < bbox_scale - 0.25,
               "scale_jitter: must be in [0, bbox_scale - 0.25) = [0, ",
               bbox_scale - 0.25, "), got ", scale_jitter);
  MSHAPE_CHECK(centre_jitter >= 0 && centre_jitter <= 64,
               "centre_jitter: must be in [0,64] pixels at 256², got ",
               centre_jitter);
}

void SynthOptions::visit(OptionsVisitor& v) {
  v.field("seed", seed);
  // The encoding's keys one by one rather than encoding.visit(v): this keeps
  // their historical order in the resolved config, whose hash a training run
  // checks on --resume (and a synthetic set records), so runs and sets made
  // before the encoding had its own struct still match.
  v.field("resolution", encoding.resolution);
  v.field("supersample", encoding.supersample);
  v.field("num_betas", num_betas);
  v.field("shape_var", shape_var);
  v.field("vertex_noise", vertex_noise);
  v.field("heatmap_sigma", encoding.heatmap_sigma);
  v.field("heatmap_truncate", encoding.heatmap_truncate);
  v.field("pose_source", pose_source);
  v.field("pose_sampler", pose_sampler);
  v.field("pose_npz", pose_npz);
  v.field("camera", camera);
  v.field("crop", crop);
  v.field("framing", framing);
  v.field("augment", augment);
}

void SynthOptions::check() const {
  encoding.check();
  MSHAPE_CHECK(num_betas > 0, "num_betas: must be > 0, got ", num_betas);
  MSHAPE_CHECK(shape_var >= 0, "shape_var: must be >= 0, got ", shape_var);
  MSHAPE_CHECK(vertex_noise >= 0, "vertex_noise: must be >= 0, got ", vertex_noise);
  pose_sampler.check();
  pose_npz.check();
  camera.check();
  crop.check();
  framing.check();
  augment.check();
}

SynthOptions clean_options(SynthOptions o) {
  o.vertex_noise = 0;
  o.crop.crop_prob = 0;
  o.crop.extreme_crop_prob = 0;
  o.augment.part_occlusion_prob = 0;
  o.augment.occlusion_box_prob = 0;
  o.augment.half_image_prob = 0;
  o.augment.joint_removal_prob = 0;
  o.augment.joint_noise = 0;
  o.augment.lr_swap_prob = 0;
  o.augment.self_hidden_input_prob = 0;
  o.augment.mask.boundary_prob = o.augment.mask.holes.prob = o.augment.mask.blobs.prob = 0;
  return o;
}

SynthGenerator::SynthGenerator(SynthOptions options, body::BodyModel model)
    : SynthGenerator(options, std::move(model), make_pose_source(options)) {}

SynthGenerator::SynthGenerator(SynthOptions options, body::BodyModel model,
                               std::shared_ptr<const PoseSource> poses)
    : opt_(std::move(options)),
      model_(std::move(model)),
      poses_(std::move(poses)),
      pool_(std::make_shared<ProxyPool>()) {
  opt_.check();
  MSHAPE_CHECK(poses_ != nullptr, "synth::SynthGenerator: no pose source");
  MSHAPE_CHECK(model_->dtype() == at::kFloat && model_->device().is_cpu(),
               "synth::SynthGenerator: the body model must be float32 on the CPU");
  MSHAPE_CHECK(model_->num_betas() >= opt_.num_betas, "synth.num_betas: ", opt_.num_betas,
               " exceeds the body model's ", model_->num_betas());
  num_vertices_ = model_->num_vertices();
  const at::Tensor f = model_->faces().to(at::kCPU).to(at::kInt).contiguous();
  faces_.assign(f.data_ptr<int32_t>(), f.data_ptr<int32_t>() + f.numel());
  const at::Tensor labels = body::resolve_part_labels(model_->data()).to(at::kInt).contiguous();
  face_labels_ = render::face_labels_from_vertex_labels(labels.data_ptr<int32_t>(), num_vertices_,
                                                        faces_.data(), num_faces());
  spdlog::debug("synth: generator with {} vertices, {} faces, poses from {}", num_vertices_,
                num_faces(), poses_->describe());
}

SynthBatch SynthGenerator::generate(int64_t first, int64_t count, int num_threads) const {
  SynthBatch b;
  run(first, count, num_threads, &b, nullptr);
  return b;
}

std::vector<SampleRecord> SynthGenerator::generate_records(int64_t first, int64_t count,
                                                           int num_threads) const {
  std::vector<SampleRecord> r;
  run(first, count, num_threads, nullptr, &r);
  return r;
}

void SynthGenerator::run(int64_t first, int64_t count, int num_threads, SynthBatch* batch,
                         std::vector<SampleRecord>* records) const {
  MSHAPE_CHECK(count > 0 && first >= 0, "synth::generate: need first >= 0 and count > 0, got ",
               first, ", ", count);
  const int R = opt_.encoding.resolution;
  const int NB = opt_.num_betas;
  const int64_t V = num_vertices_;
  const double scale = R / 256.0;

  // 1. Per-sample draws, each from the sample's own generator.
  std::vector<Rng> rngs;
  rngs.reserve(count);
  at::Tensor betas = torch::zeros({count, model_->num_betas()}, torch::kFloat);
  at::Tensor pose = torch::empty({count, kPoseDim}, torch::kFloat);
  {
    auto B = betas.accessor<float, 2>();
    float* P = pose.data_ptr<float>();
    const double sd = std::sqrt(opt_.shape_var);
    for (int64_t i = 0; i < count; ++i) {
      Rng rng(opt_.seed, stream_id("synth"), uint64_t(first + i));
      for (int k = 0; k < NB; ++k) B[i][k] = float(rng.normal(0.0, 1.0) * sd);
      poses_->sample(rng, P + i * kPoseDim);
      rngs.push_back(rng);
    }
  }

  // 2. Body forward, batched, no grad.
  at::Tensor verts, coco;
  {
    at::NoGradGuard no_grad;
    const body::BodyOutput out =
        model_->forward(betas, pose.slice(1, 3).contiguous(), pose.slice(1, 0, 3).contiguous());
    MSHAPE_CHECK(out.coco_joints.defined(), "synth: the body model gives no COCO joints");
    verts = out.vertices.contiguous();
    coco = out.coco_joints.contiguous();
  }
  const float* verts_p = verts.data_ptr<float>();
  const float* coco_p = coco.data_ptr<float>();

  if (batch) {
    batch->first_index = first;
    batch->proxy = pool_->get({count, 1 + kNumCoco, R, R});
    batch->pose = pose.slice(1, 3).contiguous();
    batch->global_orient = pose.slice(1, 0, 3).contiguous();
    batch->betas = betas.slice(1, 0, NB).contiguous();
    batch->joints2d = torch::empty({count, kNumCoco, 2}, torch::kFloat);
    batch->visibility = torch::empty({count, kNumCoco}, torch::kFloat);
    batch->cam_t = torch::empty({count, 3}, torch::kFloat);
    batch->camera = torch::empty({count, 4}, torch::kFloat);
  }
  if (records) records->assign(count, SampleRecord{});

  render::RasterOptions ropt;
  ropt.store_barycentrics = false;
  const CameraSamplingOptions& co = opt_.camera;
  const CropOptions& cr = opt_.crop;
  const FramingOptions& fr = opt_.framing;
  const bool framing_on = fr.enabled;

  // 3.-7. Per sample.
  render::parallel_for(count, num_threads, [&](int64_t i) {
    Rng& rng = rngs[i];
    const CameraDraw draw = draw_camera(co, cr, rng);
    const double* t = draw.t;
    const int mode = draw.mode;
    const std::array<double, 3> jitter = draw_framing_jitter(fr, R, rng);

    // Joints in the camera frame (targets: no vertex noise).
    float joints_cam[kNumCoco * 3];
    render::cam_from_body(coco_p + i * kNumCoco * 3, kNumCoco, t, joints_cam);
    render::Camera cam = crop_camera(draw, co, R, joints_cam);

    // Rendered mesh: vertices with 3D noise, in the camera frame. Scratch
    // buffers are per thread and reused (no page faults per sample).
    thread_local std::vector<float> vcam;
    thread_local render::Fragments frags;
    thread_local SampleRecord scratch;
    vcam.assign(verts_p + i * V * 3, verts_p + (i + 1) * V * 3);
    if (opt_.vertex_noise > 0) {
      for (float& x : vcam) x = float(x + opt_.vertex_noise * rng.uniform(-1.0, 1.0));
    }
    render::cam_from_body(vcam.data(), V, t, vcam.data());
    // synth.framing: frame by the person's box as the front end does; off
    // (default) changes nothing here and draws nothing from the stream.
    encoding::CropTransform framing;
    framing.resolution = R;
    if (framing_on) {
      render::Camera framed;
      if (person_box_camera(co, R, fr.bbox_scale, vcam.data(), V, faces_.data(), num_faces(),
                            joints_cam, jitter.data(), &framed, &framing))
        cam = crop_camera(draw, framed, joints_cam);
    }
    const int ss = opt_.encoding.supersample;
    render::Camera cam_r = cam;
    if (ss > 1) {
      // The same camera on a grid ss times finer: pixel (c, r) of the proxy
      // is exactly the block of sub-pixels [c·ss, (c+1)·ss) x [r·ss, (r+1)·ss).
      cam_r.fx *= ss;
      cam_r.fy *= ss;
      cam_r.cx *= ss;
      cam_r.cy *= ss;
      cam_r.width = cam_r.height = R * ss;
    }
    render::rasterize(cam_r, vcam.data(), V, faces_.data(), num_faces(), ropt, frags);

    SampleRecord& rec = records ? (*records)[i] : scratch;
    SampleFrame& s = rec.frame;
    s.occluders.clear();
    s.removed_parts.fill(0);
    s.removed_joints.fill(0);
    s.swapped_pairs.fill(0);
    s.width = s.height = R;
    s.silhouette.resize(size_t(R) * R);
    s.parts.resize(size_t(R) * R);
    if (ss == 1) {
      s.coverage.clear();
      for (size_t p = 0; p < s.silhouette.size(); ++p) {
        const int32_t f = frags.face_id[p];
        s.silhouette[p] = f >= 0 ? 1 : 0;
        s.parts[p] = f >= 0 ? face_labels_[f] : -1;
      }
    } else {
      // Coverage = covered fraction of the block; the 0/1 silhouette (used by
      // the augmentations' pixel counts) = coverage >= 1/2; the part label =
      // the most frequent one among the block's covered sub-pixels.
      s.coverage.resize(size_t(R) * R);
      const int Rs = R * ss;
      const float inv = 1.f / float(ss * ss);
      int counts[kNumParts];
      for (int r = 0; r < R; ++r) {
        for (int c = 0; c < R; ++c) {
          int covered = 0;
          std::fill(counts, counts + kNumParts, 0);
          for (int dy = 0; dy < ss; ++dy) {
            const int32_t* row = frags.face_id.data() + size_t(r * ss + dy) * Rs + size_t(c) * ss;
            for (int dx = 0; dx < ss; ++dx) {
              if (row[dx] < 0) continue;
              ++covered;
              const int l = face_labels_[row[dx]];
              if (l >= 0 && l < kNumParts) ++counts[l];
            }
          }
          const size_t p = size_t(r) * R + c;
          s.coverage[p] = float(covered) * inv;
          s.silhouette[p] = 2 * covered >= ss * ss ? 1 : 0;
          int best = -1;
          for (int l = 0, most = 0; l < kNumParts; ++l) {
            if (counts[l] > most) {
              most = counts[l];
              best = l;
            }
          }
          s.parts[p] = covered > 0 ? best : -1;
        }
      }
    }
    if (records) rec.clean_silhouette = s.silhouette;
    for (int k = 0; k < kNumCoco; ++k) {
      const float* j = joints_cam + 3 * k;
      double u = std::numeric_limits<double>::quiet_NaN(), v = u;
      if (j[2] > 1e-3f) cam.project(j[0], j[1], j[2], &u, &v);
      s.joints[2 * k] = float(u);
      s.joints[2 * k + 1] = float(v);
    }

    augment(s, opt_.augment, rng);

    float* proxy_out;
    if (batch) {
      proxy_out = batch->proxy.data_ptr<float>() + i * (1 + kNumCoco) * R * R;
    } else {
      rec.proxy.resize(size_t(1 + kNumCoco) * R * R);
      proxy_out = rec.proxy.data();
    }
    encoding::draw_proxy(proxy_planes(s), opt_.encoding.heatmap_sigma * scale,
                         opt_.encoding.heatmap_truncate, proxy_out);

    if (batch) {
      float* j2 = batch->joints2d.data_ptr<float>() + i * kNumCoco * 2;
      float* w = batch->visibility.data_ptr<float>() + i * kNumCoco;
      for (int k = 0; k < kNumCoco; ++k) {
        // Joints behind the camera (never in practice) get 0 and ω = 0.
        const bool ok = std::isfinite(s.joints[2 * k]) && std::isfinite(s.joints[2 * k + 1]);
        j2[2 * k] = ok ? float(2.0 * s.joints[2 * k] / R - 1.0) : 0.f;
        j2[2 * k + 1] = ok ? float(2.0 * s.joints[2 * k + 1] / R - 1.0) : 0.f;
        w[k] = s.visible[k] ? 1.f : 0.f;
      }
      float* ct = batch->cam_t.data_ptr<float>() + i * 3;
      for (int k = 0; k < 3; ++k) ct[k] = float(t[k]);
      float* cp = batch->camera.data_ptr<float>() + i * 4;
      cp[0] = float(cam.fx);
      cp[1] = float(cam.fy);
      cp[2] = float(cam.cx);
      cp[3] = float(cam.cy);
    }
    if (records) {
      rec.index = first + i;
      const float* P = pose.data_ptr<float>() + i * kPoseDim;
      std::copy(P, P + kPoseDim, rec.pose.begin());
      const float* Bp = betas.data_ptr<float>() + i * betas.size(1);
      rec.betas.assign(Bp, Bp + NB);
      rec.camera = cam;
      for (int k = 0; k < 3; ++k) rec.cam_t[k] = t[k];
      rec.crop_mode = mode;
      rec.framing = framing;
    }
  });
}

// ---------------------------------------------------------------------------

CameraDraw draw_camera(const CameraSamplingOptions& co, const CropOptions& cr, Rng& rng) {
  CameraDraw d;
  for (int k = 0; k < 3; ++k) d.t[k] = co.t_mean[k] + std::sqrt(co.t_var[k]) * rng.normal();
  d.t[2] = std::max(d.t[2], co.min_depth);
  const double u_mode = rng.uniform();
  d.zoom_c = rng.uniform(cr.crop_zoom_min, cr.crop_zoom_max);
  d.shift_x = rng.uniform(-cr.crop_shift, cr.crop_shift);
  d.shift_y = rng.uniform(-cr.crop_shift, cr.crop_shift);
  d.zoom_e = rng.uniform(cr.extreme_zoom_min, cr.extreme_zoom_max);
  d.joint_e = int(rng.randint(0, kNumCoco));
  d.jit_x = rng.uniform(-cr.extreme_jitter, cr.extreme_jitter);
  d.jit_y = rng.uniform(-cr.extreme_jitter, cr.extreme_jitter);
  d.mode = u_mode < cr.extreme_crop_prob ? 2 : u_mode < cr.extreme_crop_prob + cr.crop_prob ? 1 : 0;
  return d;
}

render::Camera crop_camera(const CameraDraw& d, const CameraSamplingOptions& co, int R,
                           const float* joints_cam) {
  render::Camera cam = render::Camera::centred(co.focal_length * (R / 256.0), R, R);
  if (d.mode == 1) {
    cam.fx = cam.fy = cam.fx * d.zoom_c;
    cam.cx += d.shift_x * R;
    cam.cy += d.shift_y * R;
  } else if (d.mode == 2) {
    cam.fx = cam.fy = cam.fx * d.zoom_e;
    const float* j = joints_cam + 3 * d.joint_e;
    if (j[2] > 0.05f) {
      cam.cx = 0.5 * R + d.jit_x * R - cam.fx * j[0] / j[2];
      cam.cy = 0.5 * R + d.jit_y * R - cam.fy * j[1] / j[2];
    }
  }
  return cam;
}

render::Camera crop_camera(const CameraDraw& d, const render::Camera& framed,
                           const float* joints_cam) {
  render::Camera cam = framed;
  const double W = framed.width, H = framed.height;
  if (d.mode == 1) {
    // Zoom about the image centre, then shift (for an unframed camera, whose
    // principal point is the centre, this is the overload above).
    cam.fx = framed.fx * d.zoom_c;
    cam.fy = framed.fy * d.zoom_c;
    cam.cx = d.zoom_c * (framed.cx - 0.5 * W) + 0.5 * W + d.shift_x * W;
    cam.cy = d.zoom_c * (framed.cy - 0.5 * H) + 0.5 * H + d.shift_y * H;
  } else if (d.mode == 2) {
    cam.fx = framed.fx * d.zoom_e;
    cam.fy = framed.fy * d.zoom_e;
    const float* j = joints_cam + 3 * d.joint_e;
    if (j[2] > 0.05f) {
      cam.cx = 0.5 * W + d.jit_x * W - cam.fx * j[0] / j[2];
      cam.cy = 0.5 * H + d.jit_y * H - cam.fy * j[1] / j[2];
    }
  }
  return cam;
}

std::array<double, 3> draw_framing_jitter(const FramingOptions& fr, int R, Rng& rng) {
  std::array<double, 3> j = {0, 0, 0};
  if (!fr.enabled) return j;
  j[0] = rng.uniform(-fr.scale_jitter, fr.scale_jitter);
  j[1] = rng.uniform(-fr.centre_jitter, fr.centre_jitter) * (R / 256.0);
  j[2] = rng.uniform(-fr.centre_jitter, fr.centre_jitter) * (R / 256.0);
  return j;
}

// synth.framing (step 4, before the paper's crops): the camera draw's R x R
// image, extended to hold the whole mesh, is rendered once; the box of its
// silhouette and in-image COCO joints x (bbox_scale + jitter) is the crop
// (encoding::person_crop, the front end's step 5), which becomes the framed
// camera; the paper's crops then act on it (crop_camera's framed overload).
// The extra render costs about one more rasterisation per sample.
bool person_box_camera(const CameraSamplingOptions& co, int R, double bbox_scale,
                       const float* verts_cam, int64_t V, const int32_t* faces, int64_t F,
                       const float* joints_cam, const double jitter[3], render::Camera* framed,
                       encoding::CropTransform* framing) {
  const render::Camera base = crop_camera(CameraDraw{}, co, R, joints_cam);  // no crop
  // Canvas: the base image, grown by whole pixels where the mesh leaves it
  // (so the box is not clipped), at most 2R beyond each side.
  double umin = 0, vmin = 0, umax = R, vmax = R;
  for (int64_t k = 0; k < 3 * F; ++k) {
    const float* p = verts_cam + 3 * size_t(faces[k]);
    if (!(p[2] > 1e-3f)) continue;
    double u, v;
    base.project(p[0], p[1], p[2], &u, &v);
    umin = std::min(umin, u), umax = std::max(umax, u);
    vmin = std::min(vmin, v), vmax = std::max(vmax, v);
  }
  const int ox = umin < 0 ? std::max(-2 * R, int(std::floor(umin)) - 1) : 0;
  const int oy = vmin < 0 ? std::max(-2 * R, int(std::floor(vmin)) - 1) : 0;
  const int x_end = umax >= R ? std::min(3 * R, int(std::ceil(umax)) + 1) : R;
  const int y_end = vmax >= R ? std::min(3 * R, int(std::ceil(vmax)) + 1) : R;
  render::Camera canvas = base;
  canvas.cx = base.cx - ox;
  canvas.cy = base.cy - oy;
  canvas.width = x_end - ox;
  canvas.height = y_end - oy;
  render::RasterOptions ropt;
  ropt.store_barycentrics = false;
  thread_local render::Fragments cf;
  thread_local std::vector<uint8_t> mask;
  render::rasterize(canvas, verts_cam, V, faces, F, ropt, cf);
  mask.resize(size_t(canvas.width) * canvas.height);
  for (size_t p = 0; p < mask.size(); ++p) mask[p] = cf.face_id[p] >= 0 ? 1 : 0;
  // The COCO joints as a detector would report them (score 1; all 17, as
  // detectors place hidden joints too); person_box keeps those in the image.
  float kp[kNumCoco * 3];
  for (int k = 0; k < kNumCoco; ++k) {
    const float* j = joints_cam + 3 * k;
    double u = std::numeric_limits<double>::quiet_NaN(), v = u;
    if (j[2] > 1e-3f) canvas.project(j[0], j[1], j[2], &u, &v);
    kp[3 * k] = float(u);
    kp[3 * k + 1] = float(v);
    kp[3 * k + 2] = 1.f;
  }
  encoding::PersonBox box;
  if (!encoding::person_box(mask.data(), canvas.width, canvas.height, size_t(canvas.width), kp, 0.5,
                            &box))
    return false;                                          // nothing in front of the camera
  box.x0 += ox, box.x1 += ox, box.y0 += oy, box.y1 += oy;  // canvas -> base pixels
  *framing = encoding::person_crop(box, bbox_scale, R, jitter[0], jitter[1], jitter[2]);
  *framed = base;
  framed->fx = framing->scale * base.fx;
  framed->fy = framing->scale * base.fy;
  framed->cx = framing->scale * base.cx + framing->offset_x;
  framed->cy = framing->scale * base.cy + framing->offset_y;
  return true;
}

// ---------------------------------------------------------------------------

void ProducerOptions::visit(OptionsVisitor& v) {
  v.field("batch_size", batch_size);
  v.field("num_workers", num_workers);
  v.field("prefetch", prefetch);
  v.field("first_batch", first_batch);
  v.field("num_batches", num_batches);
  v.field("pin_memory", pin_memory);
}

void ProducerOptions::check() const {
  MSHAPE_CHECK(batch_size > 0, "batch_size: must be > 0, got ", batch_size);
  MSHAPE_CHECK(num_workers > 0, "num_workers: must be > 0, got ", num_workers);
  MSHAPE_CHECK(prefetch > 0, "prefetch: must be > 0, got ", prefetch);
  MSHAPE_CHECK(first_batch >= 0, "first_batch: must be >= 0");
}

SynthProducer::SynthProducer(std::shared_ptr<const SynthGenerator> generator,
                             ProducerOptions options)
    : gen_(std::move(generator)), opt_(options) {
  opt_.check();
  MSHAPE_CHECK(gen_ != nullptr, "synth::SynthProducer: no generator");
  for (int w = 0; w < opt_.num_workers; ++w) workers_.emplace_back([this] { worker(); });
}

SynthProducer::~SynthProducer() { stop(); }

void SynthProducer::stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : workers_)
    if (t.joinable()) t.join();
  workers_.clear();
}

void SynthProducer::worker() {
  for (;;) {
    int64_t b;
    {
      std::unique_lock<std::mutex> lock(mu_);
      // Bounded: at most `prefetch` batches beyond the one the consumer waits for.
      cv_.wait(lock,
               [&] { return stopping_ || error_ || next_claim_ < next_deliver_ + opt_.prefetch; });
      if (stopping_ || error_) return;
      if (opt_.num_batches >= 0 && next_claim_ >= opt_.num_batches) return;
      b = next_claim_++;
    }
    try {
      const int64_t index = (opt_.first_batch + b) * opt_.batch_size;
      SynthBatch batch = gen_->generate(index, opt_.batch_size, 1);
      if (opt_.pin_memory) {
        for (at::Tensor* t : {&batch.proxy, &batch.pose, &batch.betas, &batch.global_orient,
                              &batch.joints2d, &batch.visibility, &batch.cam_t, &batch.camera})
          if (t->defined()) *t = t->pin_memory();
      }
      {
        std::lock_guard<std::mutex> lock(mu_);
        ready_.emplace(b, std::move(batch));
      }
      cv_.notify_all();
    } catch (...) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (!error_) error_ = std::current_exception();
      }
      cv_.notify_all();
      return;
    }
  }
}

bool SynthProducer::next(SynthBatch& out) {
  std::unique_lock<std::mutex> lock(mu_);
  if (opt_.num_batches >= 0 && next_deliver_ >= opt_.num_batches) return false;
  cv_.wait(lock, [&] { return error_ || stopping_ || ready_.count(next_deliver_) > 0; });
  if (ready_.count(next_deliver_) == 0) {
    if (error_) std::rethrow_exception(error_);
    fail("synth::SynthProducer::next: producer was stopped");
  }
  auto it = ready_.find(next_deliver_);
  out = std::move(it->second);
  ready_.erase(it);
  ++next_deliver_;
  lock.unlock();
  cv_.notify_all();
  return true;
}

}  // namespace mshape::synth
