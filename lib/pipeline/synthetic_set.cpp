#include "pipeline/synthetic_set.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include <cmath>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>

#include "body/model_data.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "core/random.h"
#include "encoding/proxy.h"
#include "io/config.h"
#include "io/json_file.h"
#include "io/npy.h"
#include "render/camera.h"
#include "render/rasterizer.h"
#include "render/shading.h"
#include "synth/augment.h"
#include "synth/camera_draw.h"
#include "synth/pose.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

const char* const kViewNames[kNumViews] = {"front", "back", "left", "right"};
// Body frame: facing +z, left at +x; p_cam = diag(1,-1,-1) p_body + t, so yaw 0
// faces the camera and yaw −π/2 turns the body's left side (+x) towards it.
const double kViewYaw[kNumViews] = {0.0, M_PI, -M_PI / 2, M_PI / 2};

namespace {

constexpr int kJ = synth::kNumCoco;

void pack_bits(const std::vector<uint8_t>& sil, int R, uint8_t* out) {
  const int RB = R / 8;
  for (int r = 0; r < R; ++r)
    for (int cb = 0; cb < RB; ++cb) {
      uint8_t byte = 0;
      for (int bit = 0; bit < 8; ++bit)
        byte = uint8_t(byte | ((sil[size_t(r) * R + cb * 8 + bit] ? 1 : 0) << (7 - bit)));
      out[size_t(r) * RB + cb] = byte;
    }
}

std::shared_ptr<const synth::PoseSource> pose_source(const synth::SynthOptions& o) {
  if (o.pose_source == synth::PoseSourceKind::kNpz) return std::make_shared<synth::NpzPoseSource>(o.pose_npz);
  return std::make_shared<synth::PoseSampler>(o.pose_sampler);
}

std::string missing_message(const std::string& file) {
  return str_cat(file,
                 ": not found; the synthetic evaluation set is made by `eval --dataset synthetic "
                 "--data-root DIR` (written on first use) — see docs/data.md");
}

}  // namespace

void SyntheticSetOptions::check() const {
  MSHAPE_CHECK(num_bodies >= 1, "num_bodies must be >= 1, got ", num_bodies);
  MSHAPE_CHECK(view_pitch_std >= 0 && view_roll_std >= 0,
               "view_pitch_std/view_roll_std must be >= 0");
  MSHAPE_CHECK(synth.encoding.resolution % 8 == 0,
               "synth.resolution must be a multiple of 8 (bit-packed ",
               "silhouettes), got ", synth.encoding.resolution);
  synth.check();
}

void write_synthetic_set(const std::string& dir, const SyntheticSetOptions& options,
                         body::BodyModel& body, const std::string& body_model_name) {
  options.check();
  MSHAPE_CHECK(body->dtype() == at::kFloat && body->device().is_cpu(),
               "write_synthetic_set: the body model must be float32 on the CPU");
  const synth::SynthOptions& so = options.synth;
  MSHAPE_CHECK(body->num_betas() >= so.num_betas, "synthetic set: synth.num_betas ", so.num_betas,
               " exceeds the body model's ", body->num_betas());
  const int M = options.num_bodies, R = so.encoding.resolution, NB = so.num_betas, RB = R / 8;
  const int64_t V = body->num_vertices();
  const uint64_t seed = derive_seed(so.seed, stream_id("synthetic_eval_set"));
  const auto poses_src = pose_source(so);

  std::vector<int32_t> faces;
  {
    const at::Tensor f = body->faces().to(at::kCPU).to(at::kInt).contiguous();
    faces.assign(f.data_ptr<int32_t>(), f.data_ptr<int32_t>() + f.numel());
  }
  const int64_t F = int64_t(faces.size() / 3);
  const at::Tensor labels = body::resolve_part_labels(body->data()).to(at::kInt).contiguous();
  const std::vector<int32_t> face_labels =
      render::face_labels_from_vertex_labels(labels.data_ptr<int32_t>(), V, faces.data(), F);

  auto f32 = [](std::vector<int64_t> s) { return torch::zeros(s, torch::kFloat); };
  auto u8 = [](std::vector<int64_t> s) { return torch::zeros(s, torch::kUInt8); };
  at::Tensor betas = f32({M, NB}), poses = f32({M, kNumViews, 72}), cam_t = f32({M, kNumViews, 3}),
             camera = f32({M, kNumViews, 2, 4}), joints2d = f32({M, kNumViews, 2, kJ, 2}),
             target_joints2d = f32({M, kNumViews, 2, kJ, 2});
  at::Tensor vis = u8({M, kNumViews, 2, kJ}), target_vis = u8({M, kNumViews, 2, kJ});
  at::Tensor crop_mode = torch::zeros({M, kNumViews}, torch::kInt);
  at::Tensor sil[2] = {u8({M, kNumViews, R, RB}), u8({M, kNumViews, R, RB})};

  float* betas_p = betas.data_ptr<float>();
  float* poses_p = poses.data_ptr<float>();
  float* cam_t_p = cam_t.data_ptr<float>();
  float* camera_p = camera.data_ptr<float>();
  float* j2d_p = joints2d.data_ptr<float>();
  float* tj2d_p = target_joints2d.data_ptr<float>();
  uint8_t* vis_p = vis.data_ptr<uint8_t>();
  uint8_t* tvis_p = target_vis.data_ptr<uint8_t>();
  int32_t* mode_p = crop_mode.data_ptr<int32_t>();
  uint8_t* sil_p[2] = {sil[0].data_ptr<uint8_t>(), sil[1].data_ptr<uint8_t>()};
  const auto& co = so.camera;
  const auto& cr = so.crop;
  const auto& fr = so.framing;
  render::RasterOptions ropt;
  ropt.store_barycentrics = false;
  const int chunk = 64;  // bodies per batched body forward
  ProgressBar bar(M, "synthetic set");
  for (int b0 = 0; b0 < M; b0 += chunk) {
    const int nb = std::min(chunk, M - b0), n = nb * kNumViews;
    at::Tensor bb = torch::zeros({n, body->num_betas()}, torch::kFloat);
    at::Tensor pp = torch::zeros({n, 72}, torch::kFloat);
    std::vector<Rng> rngs;
    rngs.reserve(n);
    for (int i = 0; i < nb; ++i) {
      const int b = b0 + i;
      Rng rb(seed, stream_id("synthetic_set/body"), uint64_t(b));
      const double sd = std::sqrt(so.shape_var);
      for (int k = 0; k < NB; ++k) betas_p[b * NB + k] = float(rb.normal() * sd);
      for (int v = 0; v < kNumViews; ++v) {
        Rng rv(seed, stream_id("synthetic_set/view"), uint64_t(b) * kNumViews + v);
        float pose[72];
        poses_src->sample(rv, pose);
        const double pitch = rv.normal() * options.view_pitch_std;
        const double roll = rv.normal() * options.view_roll_std;
        synth::yaw_pitch_roll_to_axis_angle(kViewYaw[v], pitch, roll, pose);
        const int64_t row = int64_t(i) * kNumViews + v, bv = int64_t(b) * kNumViews + v;
        std::copy(pose, pose + 72, poses_p + bv * 72);
        std::copy(pose, pose + 72, pp.data_ptr<float>() + row * 72);
        std::copy(betas_p + b * NB, betas_p + (b + 1) * NB,
                  bb.data_ptr<float>() + row * bb.size(1));
        rngs.push_back(rv);
      }
    }
    at::Tensor verts, coco;
    {
      at::NoGradGuard no_grad;
      const auto out =
          body->forward(bb, pp.slice(1, 3).contiguous(), pp.slice(1, 0, 3).contiguous());
      MSHAPE_CHECK(out.coco_joints.defined(), "synthetic set: the body model gives no COCO joints");
      verts = out.vertices.contiguous();
      coco = out.coco_joints.contiguous();
    }
    const float* verts_p = verts.data_ptr<float>();
    const float* coco_p = coco.data_ptr<float>();

    render::parallel_for(n, options.threads, [&](int64_t i) {
      const int b = b0 + int(i / kNumViews), v = int(i % kNumViews);
      Rng& rng = rngs[size_t(i)];
      // Camera and crop draws of the training generator (synth/camera_draw.h).
      synth::CameraDraw draw = synth::draw_camera(co, cr, rng);
      if (!options.crop_corrupted) draw.mode = 0;
      // synth.framing's jitter, in the generator's order (nothing drawn when off).
      const std::array<double, 3> jitter = synth::draw_framing_jitter(fr, R, rng);
      const double* t = draw.t;
      const int mode = draw.mode;
      float joints_cam[kJ * 3];
      render::cam_from_body(coco_p + i * kJ * 3, kJ, t, joints_cam);
      const int64_t bv = int64_t(b) * kNumViews + v;
      for (int k = 0; k < 3; ++k) cam_t_p[bv * 3 + k] = float(t[k]);
      mode_p[bv] = mode;

      std::vector<float> vcam(verts_p + i * V * 3, verts_p + (i + 1) * V * 3);
      std::vector<float> noisy = vcam;
      if (so.vertex_noise > 0)
        for (float& x : noisy) x = float(x + so.vertex_noise * rng.uniform(-1.0, 1.0));
      render::cam_from_body(vcam.data(), V, t, vcam.data());
      render::cam_from_body(noisy.data(), V, t, noisy.data());

      synth::CameraDraw clean_draw = draw;
      clean_draw.mode = 0;
      render::Camera clean_cam = synth::crop_camera(clean_draw, co, R, joints_cam);
      render::Camera cam = synth::crop_camera(draw, co, R, joints_cam);
      if (fr.enabled) {
        // Both variants framed by the clean mesh's person box (the front
        // end's rule, as in training); the corrupted one then gets the crops.
        render::Camera framed;
        encoding::CropTransform framing;
        if (synth::person_box_camera(co, R, fr.bbox_scale, vcam.data(), V, faces.data(), F,
                                     joints_cam, jitter.data(), &framed, &framing)) {
          clean_cam = synth::crop_camera(clean_draw, framed, joints_cam);
          cam = synth::crop_camera(draw, framed, joints_cam);
        }
      }
      render::Fragments frags;
      for (int variant = 0; variant < 2; ++variant) {
        const render::Camera& c = variant == 0 ? clean_cam : cam;
        render::rasterize(c, variant == 0 ? vcam.data() : noisy.data(), V, faces.data(), F, ropt,
                          frags);
        synth::SampleFrame s;
        s.width = s.height = R;
        s.silhouette.resize(size_t(R) * R);
        s.parts.resize(size_t(R) * R);
        for (size_t p = 0; p < s.silhouette.size(); ++p) {
          const int32_t f = frags.face_id[p];
          s.silhouette[p] = f >= 0 ? 1 : 0;
          s.parts[p] = f >= 0 ? face_labels[size_t(f)] : -1;
        }
        for (int k = 0; k < kJ; ++k) {
          const float* j = joints_cam + 3 * k;
          double u = std::numeric_limits<double>::quiet_NaN(), w = u;
          if (j[2] > 1e-3f) c.project(j[0], j[1], j[2], &u, &w);
          s.joints[2 * k] = float(u);
          s.joints[2 * k + 1] = float(w);
        }
        if (variant == 0) {
          synth::compute_visibility(s, so.augment.visibility_radius,
                                    so.augment.visibility_min_pixels,
                                    so.augment.visibility_own_part);
        } else {
          synth::augment(s, so.augment, rng);
        }
        pack_bits(s.silhouette, R, sil_p[variant] + bv * R * RB);
        const int64_t bvv = bv * 2 + variant;
        float* cp = camera_p + bvv * 4;
        cp[0] = float(c.fx);
        cp[1] = float(c.fy);
        cp[2] = float(c.cx);
        cp[3] = float(c.cy);
        float* jin = j2d_p + bvv * kJ * 2;
        float* jt = tj2d_p + bvv * kJ * 2;
        uint8_t* win = vis_p + bvv * kJ;
        uint8_t* wt = tvis_p + bvv * kJ;
        for (int k = 0; k < 2 * kJ; ++k) {
          jin[k] = s.input_joints[k];
          jt[k] = s.joints[k];
        }
        for (int k = 0; k < kJ; ++k) {
          win[k] = s.input_visible[k];
          wt[k] = s.visible[k];
        }
      }
    });
    bar.tick(nb);
  }
  bar.finish();

  make_dirs(dir);
  io::Npz lab;
  lab["betas"] = io::NpyArray::from_tensor(betas);
  lab["poses"] = io::NpyArray::from_tensor(poses);
  lab["cam_t"] = io::NpyArray::from_tensor(cam_t);
  lab["camera"] = io::NpyArray::from_tensor(camera);
  lab["joints2d"] = io::NpyArray::from_tensor(joints2d);
  lab["visibility"] = io::NpyArray::from_tensor(vis);
  lab["target_joints2d"] = io::NpyArray::from_tensor(target_joints2d);
  lab["target_visibility"] = io::NpyArray::from_tensor(target_vis);
  lab["crop_mode"] = io::NpyArray::from_tensor(crop_mode);
  io::save_npz(dir + "/labels.npz", lab, true);
  io::Npz sn;
  sn["clean"] = io::NpyArray::from_tensor(sil[0]);
  sn["corrupted"] = io::NpyArray::from_tensor(sil[1]);
  io::save_npz(dir + "/silhouettes.npz", sn, true);
  SyntheticSetOptions resolved = options;
  io::write_resolved_config(dir, resolved, "generation.yaml");
  nlohmann::json meta;
  meta["format"] = kSyntheticSetFormat;
  meta["num_bodies"] = M;
  meta["resolution"] = R;
  meta["num_betas"] = NB;
  nlohmann::json views = nlohmann::json::array(), yaw = nlohmann::json::array();
  for (int v = 0; v < kNumViews; ++v) {
    views.push_back(kViewNames[v]);
    yaw.push_back(kViewYaw[v]);
  }
  meta["views"] = views;
  meta["yaw"] = yaw;
  meta["seed"] = so.seed;
  meta["body_model"] = body_model_name;
  meta["num_vertices"] = V;
  meta["options_hash"] = io::config_hash(resolved);
  io::save_json_file(dir + "/meta.json", meta);  // last: its presence marks a complete set
  spdlog::info("synthetic set: {} bodies x {} views x (clean, corrupted) at {}² in {}", M,
               kNumViews, R, dir);
}

SyntheticSet load_synthetic_set(const std::string& dir) {
  for (const char* f : {"meta.json", "labels.npz", "silhouettes.npz"})
    MSHAPE_CHECK(fs::exists(dir + "/" + f), missing_message(dir + "/" + f));
  const std::string meta_path = dir + "/meta.json";
  const nlohmann::json meta = io::load_json_file(meta_path);
  MSHAPE_CHECK(meta.is_object() && meta.contains("format") && meta.at("format").is_string() &&
                   meta.at("format").get<std::string>() == kSyntheticSetFormat,
               meta_path, ": not a synthetic evaluation set (format must be '", kSyntheticSetFormat,
               "')");
  SyntheticSet s;
  s.dir = dir;
  try {
    s.num_bodies = int(io::json_int(meta.at("num_bodies")));
    s.resolution = int(io::json_int(meta.at("resolution")));
    s.body_model = meta.contains("body_model") ? meta.at("body_model").get<std::string>() : "";
    s.num_vertices = meta.contains("num_vertices") ? io::json_int(meta.at("num_vertices")) : 0;
  } catch (const nlohmann::json::exception& e) {
    io::json_error(meta_path, e);
  }
  const int64_t M = s.num_bodies, R = s.resolution;
  const std::string lp = dir + "/labels.npz", sp = dir + "/silhouettes.npz";
  const io::Npz lab = io::load_npz(lp);
  auto get = [&](const io::Npz& z, const std::string& file, const char* key,
                 std::vector<int64_t> shape, at::ScalarType dt) {
    at::Tensor t = io::npz_tensor(z, key, file);
    MSHAPE_CHECK(t.sizes() == at::IntArrayRef(shape), file, ": key '", key, "': expected shape ",
                 io::shape_str(shape), ", got ", io::shape_str(t.sizes().vec()));
    MSHAPE_CHECK(t.scalar_type() == dt, file, ": key '", key, "': unexpected dtype");
    return t;
  };
  const at::Tensor b = io::npz_tensor(lab, "betas", lp);
  MSHAPE_CHECK(b.dim() == 2 && b.size(0) == M, lp, ": key 'betas': expected [", M, ",NB]");
  s.betas = b.to(torch::kFloat);
  s.poses = get(lab, lp, "poses", {M, kNumViews, 72}, torch::kFloat);
  s.cam_t = get(lab, lp, "cam_t", {M, kNumViews, 3}, torch::kFloat);
  s.camera = get(lab, lp, "camera", {M, kNumViews, 2, 4}, torch::kFloat);
  s.joints2d = get(lab, lp, "joints2d", {M, kNumViews, 2, kJ, 2}, torch::kFloat);
  s.visibility = get(lab, lp, "visibility", {M, kNumViews, 2, kJ}, torch::kUInt8);
  s.target_joints2d = get(lab, lp, "target_joints2d", {M, kNumViews, 2, kJ, 2}, torch::kFloat);
  s.target_visibility = get(lab, lp, "target_visibility", {M, kNumViews, 2, kJ}, torch::kUInt8);
  s.crop_mode = get(lab, lp, "crop_mode", {M, kNumViews}, torch::kInt);
  const io::Npz sz = io::load_npz(sp);
  s.silhouettes[0] = get(sz, sp, "clean", {M, kNumViews, R, R / 8}, torch::kUInt8);
  s.silhouettes[1] = get(sz, sp, "corrupted", {M, kNumViews, R, R / 8}, torch::kUInt8);
  return s;
}

std::vector<uint8_t> synthetic_silhouette(const SyntheticSet& set, int variant, int64_t image) {
  MSHAPE_CHECK(variant == 0 || variant == 1, "synthetic set: variant must be 0 or 1");
  MSHAPE_CHECK(image >= 0 && image < set.num_images(), "synthetic set: image ", image,
               " out of range");
  const int R = set.resolution, RB = R / 8;
  const uint8_t* p = set.silhouettes[variant].data_ptr<uint8_t>() + image * R * RB;
  std::vector<uint8_t> out(size_t(R) * R);
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < R; ++c)
      out[size_t(r) * R + c] = (p[size_t(r) * RB + c / 8] >> (7 - c % 8)) & 1;
  return out;
}

at::Tensor make_synthetic_proxies(const SyntheticSet& set, int variant, int64_t first,
                                  int64_t count, const encoding::ProxyEncoding& encoding) {
  MSHAPE_CHECK(first >= 0 && count >= 1 && first + count <= set.num_images(),
               "synthetic set: images [", first, ",", first + count, ") out of range (",
               set.num_images(), " images)");
  const int S = set.resolution, R = encoding.resolution;
  encoding::ProxyInputOptions input;
  input.joint_threshold = 0.5;      // confidence = stored 0/1 "drawn" flag
  input.drop_out_of_frame = false;  // as the generator: noised joints near the border still draw
  const encoding::CropTransform crop = encoding::square_crop(0.5 * S, 0.5 * S, S, R);
  at::Tensor out = torch::empty({count, 1 + kJ, R, R}, torch::kFloat);
  const at::Tensor j = set.joints2d.select(2, variant).reshape({-1, kJ, 2}).contiguous();
  const at::Tensor w = set.visibility.select(2, variant).reshape({-1, kJ}).contiguous();
  render::parallel_for(count, 0, [&](int64_t k) {
    const int64_t i = first + k;
    std::vector<uint8_t> sil = synthetic_silhouette(set, variant, i);
    cv::Mat mask(S, S, CV_8UC1, sil.data());
    float j3[kJ * 3];
    const float* jp = j.data_ptr<float>() + i * kJ * 2;
    const uint8_t* wp = w.data_ptr<uint8_t>() + i * kJ;
    for (int q = 0; q < kJ; ++q) {
      const bool on = wp[q] && std::isfinite(jp[2 * q]) && std::isfinite(jp[2 * q + 1]);
      j3[3 * q] = on ? jp[2 * q] : 0.f;
      j3[3 * q + 1] = on ? jp[2 * q + 1] : 0.f;
      j3[3 * q + 2] = on ? 1.f : 0.f;
    }
    const encoding::Proxy p = encoding::make_proxy(mask, j3, crop, encoding, input);
    std::memcpy(out[k].data_ptr<float>(), p.data.data(), p.data.size() * sizeof(float));
  });
  return out;
}

}  // namespace mshape::pipeline
