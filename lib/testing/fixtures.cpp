#include "testing/fixtures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <spdlog/spdlog.h>
#include "core/torch_api.h"
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/random.h"
#include "data/npz_check.h"
#include "data/pw3d.h"
#include "data/ssp3d.h"
#include "geometry/rotation.h"
#include "io/image.h"
#include "io/npy.h"
#include "render/camera.h"
#include "render/rasterizer.h"
#include "render/shading.h"
#include "synth/pose.h"

namespace mshape::data {
namespace {

struct Bodies {
  at::Tensor vertices;  // [B,V,3] float32, CPU
  at::Tensor coco;      // [B,17,3] float32, CPU
};

// Poses [B,72] with camera-frame global orientation (dataset convention).
Bodies pose_bodies(body::BodyModel& model, const at::Tensor& betas, const at::Tensor& poses) {
  torch::NoGradGuard no_grad;
  const auto opts = torch::TensorOptions().dtype(model->dtype()).device(model->device());
  const at::Tensor b = betas.to(opts);
  const at::Tensor p = poses.to(opts);
  body::BodyOutput out =
      model->forward(b, p.slice(1, 3, 72).contiguous(), p.slice(1, 0, 3).contiguous());
  MSHAPE_CHECK(out.coco_joints.defined(),
               "data fixtures: the body model has no COCO-17 joints (coco_joints option off)");
  return {out.vertices.to(torch::kCPU, torch::kFloat32).contiguous(),
          out.coco_joints.to(torch::kCPU, torch::kFloat32).contiguous()};
}

// Body-frame poses from the sampler with the global orientation turned into
// the camera frame: R_cam = diag(1,-1,-1) · R_body (render/camera.h).
at::Tensor sample_camera_frame_poses(int64_t n, uint64_t seed, const char* stream) {
  synth::PoseSamplerOptions po;
  po.family_weights = {1.0, 1.0, 0.0, 0.0, 0.0};  // standing, walking: whole bodies in view
  synth::PoseSampler sampler(po);
  at::Tensor poses = torch::empty({n, 72}, torch::kFloat32);
  for (int64_t i = 0; i < n; ++i) {
    Rng rng(seed, stream_id(stream), uint64_t(i));
    sampler.sample(rng, poses.data_ptr<float>() + i * 72);
  }
  const at::Tensor flip = torch::diag(torch::tensor({1.0, -1.0, -1.0}, torch::kFloat64));
  const at::Tensor r_body =
      geometry::axis_angle_to_matrix(poses.slice(1, 0, 3).to(torch::kFloat64));
  const at::Tensor r_cam = torch::matmul(flip, r_body);
  poses.slice(1, 0, 3).copy_(geometry::matrix_to_axis_angle(r_cam).to(torch::kFloat32));
  return poses;
}

std::vector<int32_t> faces_int32(body::BodyModel& model) {
  const at::Tensor f = model->faces().to(torch::kCPU, torch::kInt32).contiguous();
  return std::vector<int32_t>(f.data_ptr<int32_t>(), f.data_ptr<int32_t>() + f.numel());
}

struct Render {
  std::vector<uint8_t> silhouette;  // [H*W] 0/1
  std::vector<uint8_t> rgb;         // [H*W*3]
};

Render render_body(const render::Camera& cam, const float* vertices, int64_t num_vertices,
                   const float t[3], const std::vector<int32_t>& faces, Rng& rng, bool shade) {
  std::vector<float> vc(size_t(num_vertices) * 3);
  for (int64_t v = 0; v < num_vertices; ++v)
    for (int c = 0; c < 3; ++c) vc[size_t(3 * v + c)] = vertices[3 * v + c] + t[c];
  render::Fragments fr;
  render::RasterOptions ro;
  ro.store_barycentrics = shade;
  render::rasterize(cam, vc.data(), num_vertices, faces.data(), int64_t(faces.size() / 3), ro, fr);
  Render out;
  out.silhouette = render::silhouette(fr);
  // Drawn whether or not the picture is shaded, so that the labels drawn
  // after it do not depend on `shade`.
  double a[3], b[3], albedo[3];
  for (int c = 0; c < 3; ++c) {
    a[c] = rng.uniform(40, 215);
    b[c] = rng.uniform(40, 215);
    albedo[c] = rng.uniform(0.4, 0.9);
  }
  if (shade) {
    // Smooth two-colour gradient background: enough texture for a picture,
    // nothing a test depends on.
    const int W = cam.width, H = cam.height;
    std::vector<uint8_t> bg(size_t(W) * H * 3);
    for (int r = 0; r < H; ++r)
      for (int col = 0; col < W; ++col) {
        const double s = 0.5 * (double(r) / H + double(col) / W);
        for (int c = 0; c < 3; ++c)
          bg[(size_t(r) * W + col) * 3 + c] = uint8_t(std::lround(a[c] + (b[c] - a[c]) * s));
      }
    render::ShadeOptions so;
    so.colour = {float(albedo[0]), float(albedo[1]), float(albedo[2])};
    out.rgb = render::shade_lambert(fr, vc.data(), num_vertices, faces.data(),
                                    int64_t(faces.size() / 3), so, bg.data());
  }
  return out;
}

// Tight box of the silhouette in the continuous pixel frame: x0, y0, x1, y1.
bool silhouette_box(const std::vector<uint8_t>& sil, int W, int H, double box[4]) {
  int c0 = W, c1 = -1, r0 = H, r1 = -1;
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c)
      if (sil[size_t(r) * W + c]) {
        c0 = std::min(c0, c);
        c1 = std::max(c1, c);
        r0 = std::min(r0, r);
        r1 = std::max(r1, r);
      }
  if (c1 < 0) return false;
  box[0] = c0;
  box[1] = r0;
  box[2] = c1 + 1;
  box[3] = r1 + 1;
  return true;
}

cv::Mat gray_mask(const std::vector<uint8_t>& sil, int W, int H) {
  cv::Mat m(H, W, CV_8UC1);
  for (int r = 0; r < H; ++r)
    for (int c = 0; c < W; ++c) m.at<uint8_t>(r, c) = sil[size_t(r) * W + c] ? 255 : 0;
  return m;
}

// (x, y, confidence) of projected joints; off-image joints get confidence 0.
void project_joints(const render::Camera& cam, const float* coco, const float t[3], Rng& rng,
                    double low_conf_prob, float* out17x3) {
  for (int k = 0; k < kNumCoco; ++k) {
    double u, v;
    cam.project(coco[3 * k] + t[0], coco[3 * k + 1] + t[1], coco[3 * k + 2] + t[2], &u, &v);
    const bool low = rng.bernoulli(low_conf_prob);
    double conf = low ? rng.uniform(0.0, 0.02) : rng.uniform(0.3, 1.0);
    if (!(u >= 0 && u < cam.width && v >= 0 && v < cam.height)) conf = 0.0;
    out17x3[3 * k] = float(u);
    out17x3[3 * k + 1] = float(v);
    out17x3[3 * k + 2] = float(conf);
  }
}

std::string two_digits(int v, int width) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%0*d", width, v);
  return buf;
}

}  // namespace

Ssp3dFixture write_ssp3d_fixture(const std::string& root, body::BodyModel& model,
                                 const Ssp3dFixtureOptions& opt) {
  MSHAPE_CHECK(!opt.images_per_subject.empty(), "write_ssp3d_fixture: no subjects");
  for (int c : opt.images_per_subject)
    MSHAPE_CHECK(c >= 1, "write_ssp3d_fixture: images_per_subject entries must be >= 1");
  MSHAPE_CHECK(model->num_betas() >= 10, "write_ssp3d_fixture: the body model needs 10 betas");
  const int S = int(opt.images_per_subject.size());
  Ssp3dFixture fx;
  fx.root = root;
  for (int s = 0; s < S; ++s)
    for (int j = 0; j < opt.images_per_subject[size_t(s)]; ++j) {
      fx.subject.push_back(s);
      fx.fnames.push_back("subject" + two_digits(s, 2) + "_" + two_digits(j, 4) + ".png");
    }
  const int64_t N = int64_t(fx.fnames.size());

  Rng shape_rng(opt.seed, stream_id("ssp3d_fixture_shapes"), 0);
  at::Tensor subject_betas = torch::empty({S, 10}, torch::kFloat32);
  for (int64_t i = 0; i < subject_betas.numel(); ++i)
    subject_betas.data_ptr<float>()[i] = float(shape_rng.normal(0.0, opt.beta_std));
  at::Tensor shapes = torch::empty({N, 10}, torch::kFloat32);
  for (int64_t i = 0; i < N; ++i) shapes[i].copy_(subject_betas[fx.subject[size_t(i)]]);
  const at::Tensor poses = sample_camera_frame_poses(N, opt.seed, "ssp3d_fixture_poses");
  at::Tensor betas_model = torch::zeros({N, model->num_betas()}, torch::kFloat32);
  betas_model.slice(1, 0, 10).copy_(shapes);
  const Bodies bodies = pose_bodies(model, betas_model, poses);
  const int64_t V = bodies.vertices.size(1);
  const std::vector<int32_t> faces = faces_int32(model);

  const render::Camera cam =
      render::Camera::centred(opt.focal_length, opt.image_size, opt.image_size);
  at::Tensor cam_trans = torch::empty({N, 3}, torch::kFloat32);
  at::Tensor joints2d = torch::empty({N, kNumCoco, 3}, torch::kFloat32);
  at::Tensor centres = torch::empty({N, 2}, torch::kFloat32);
  at::Tensor whs = torch::empty({N}, torch::kFloat32);
  std::vector<std::string> genders;
  make_dirs(detail::join_path(root, "images"));
  make_dirs(detail::join_path(root, "silhouettes"));
  const int W = opt.image_size;
  for (int64_t i = 0; i < N; ++i) {
    Rng rng(opt.seed, stream_id("ssp3d_fixture_image"), uint64_t(i));
    float* t = cam_trans.data_ptr<float>() + 3 * i;
    t[0] = float(rng.uniform(-0.05, 0.05));
    t[1] =
        float(rng.uniform(0.05, 0.2));  // pelvis slightly below the centre: the whole body in view
    t[2] = float(rng.uniform(opt.depth_min, opt.depth_max));
    const Render r = render_body(cam, bodies.vertices.data_ptr<float>() + i * V * 3, V, t, faces,
                                 rng, opt.write_images);
    project_joints(cam, bodies.coco.data_ptr<float>() + i * kNumCoco * 3, t, rng,
                   opt.low_confidence_prob, joints2d.data_ptr<float>() + i * kNumCoco * 3);
    double box[4];
    MSHAPE_CHECK(silhouette_box(r.silhouette, W, W, box), "write_ssp3d_fixture: image ", i,
                 " has an empty silhouette (body out of view)");
    // Stored as (row, col), like the dataset.
    centres[i][0] = float(0.5 * (box[1] + box[3]));
    centres[i][1] = float(0.5 * (box[0] + box[2]));
    whs[i] = float(std::max(box[2] - box[0], box[3] - box[1]));
    genders.push_back(fx.subject[size_t(i)] % 2 == 0 ? "m" : "f");
    const std::string& fname = fx.fnames[size_t(i)];
    io::save_png(detail::join_path(detail::join_path(root, "silhouettes"), fname),
                 gray_mask(r.silhouette, W, W));
    if (opt.write_images) {
      cv::Mat rgb(W, W, CV_8UC3, const_cast<uint8_t*>(r.rgb.data()));
      io::save_png(detail::join_path(detail::join_path(root, "images"), fname), rgb);
    } else {
      io::save_png(detail::join_path(detail::join_path(root, "images"), fname),
                   gray_mask(r.silhouette, W, W));
    }
  }

  io::Npz npz;
  npz["fnames"] = io::NpyArray::from_strings(fx.fnames);
  npz["shapes"] = io::NpyArray::from_tensor(shapes);
  npz["poses"] = io::NpyArray::from_tensor(poses);
  npz["cam_trans"] = io::NpyArray::from_tensor(cam_trans);
  npz["joints2D"] = io::NpyArray::from_tensor(joints2d);
  npz["bbox_centres"] = io::NpyArray::from_tensor(centres);
  npz["bbox_whs"] = io::NpyArray::from_tensor(whs);
  npz["genders"] = io::NpyArray::from_strings(genders);
  io::save_npz(detail::join_path(root, "labels.npz"), npz, true);
  spdlog::debug("ssp3d fixture: {} images of {} subjects at {}", N, S, root);
  return fx;
}

Ssp3dFixture write_ssp3d_fixture(const std::string& root, body::BodyModel& model, int n_subjects,
                                 int images_per_subject, uint64_t seed) {
  MSHAPE_CHECK(n_subjects >= 1 && images_per_subject >= 1,
               "write_ssp3d_fixture: need n_subjects >= 1 and images_per_subject >= 1");
  Ssp3dFixtureOptions opt;
  opt.images_per_subject.assign(size_t(n_subjects), images_per_subject);
  opt.seed = seed;
  return write_ssp3d_fixture(root, model, opt);
}

Pw3dFixture write_pw3d_fixture(const std::string& root, body::BodyModel& model,
                               const Pw3dFixtureOptions& opt) {
  MSHAPE_CHECK(opt.num_samples >= 1 && opt.num_sequences >= 1,
               "write_pw3d_fixture: need num_samples >= 1 and num_sequences >= 1");
  MSHAPE_CHECK(model->num_betas() >= 10, "write_pw3d_fixture: the body model needs 10 betas");
  const int64_t N = opt.num_samples;
  Pw3dFixture fx;
  fx.root = root;
  fx.npz_path = detail::join_path(root, "3dpw_test.npz");
  fx.regressor_path = detail::join_path(root, "J_regressor_h36m.npy");

  Rng shape_rng(opt.seed, stream_id("pw3d_fixture_shapes"), 0);
  at::Tensor shapes = torch::empty({N, 10}, torch::kFloat32);
  for (int64_t i = 0; i < shapes.numel(); ++i)
    shapes.data_ptr<float>()[i] = float(shape_rng.normal(0.0, opt.beta_std));
  const at::Tensor poses = sample_camera_frame_poses(N, opt.seed, "pw3d_fixture_poses");
  at::Tensor betas_model = torch::zeros({N, model->num_betas()}, torch::kFloat32);
  betas_model.slice(1, 0, 10).copy_(shapes);
  const Bodies bodies = pose_bodies(model, betas_model, poses);
  fx.vertices = bodies.vertices;
  const int64_t V = bodies.vertices.size(1);
  const std::vector<int32_t> faces = faces_int32(model);

  const int W = opt.image_width, H = opt.image_height;
  const render::Camera cam = render::Camera::centred(opt.focal_length, W, H);
  std::vector<std::string> imgnames, genders_s;
  at::Tensor center = torch::empty({N, 2}, torch::kFloat32);
  at::Tensor box = torch::empty({N}, torch::kFloat32);
  at::Tensor genders_i = torch::empty({N}, torch::kInt64);
  at::Tensor part = torch::zeros({N, 24, 3}, torch::kFloat32);
  for (int64_t i = 0; i < N; ++i) {
    Rng rng(opt.seed, stream_id("pw3d_fixture_image"), uint64_t(i));
    const int seq = int(i % opt.num_sequences);
    const std::string name = "imageFiles/seq_" + two_digits(seq, 2) + "/image_" +
                             two_digits(int(i / opt.num_sequences), 5) + ".jpg";
    imgnames.push_back(name);
    const float t[3] = {float(rng.uniform(-0.1, 0.1)), float(rng.uniform(0.05, 0.2)),
                        float(rng.uniform(opt.depth_min, opt.depth_max))};
    const Render r =
        render_body(cam, bodies.vertices.data_ptr<float>() + i * V * 3, V, t, faces, rng, true);
    float j17[kNumCoco * 3];
    project_joints(cam, bodies.coco.data_ptr<float>() + i * kNumCoco * 3, t, rng, 0.0, j17);
    for (int k = 0; k < kNumCoco; ++k)
      for (int c = 0; c < 3; ++c) part[i][kSpin24ToCoco[size_t(k)]][c] = j17[3 * k + c];
    double b[4];
    MSHAPE_CHECK(silhouette_box(r.silhouette, W, H, b), "write_pw3d_fixture: image ", i,
                 " has an empty silhouette (body out of view)");
    center[i][0] = float(0.5 * (b[0] + b[2]));
    center[i][1] = float(0.5 * (b[1] + b[3]));
    // SPIN: scale = 1.2 * max side / 200.
    box[i] = float(1.2 * std::max(b[2] - b[0], b[3] - b[1]));
    const bool male = i % 2 == 0;
    genders_s.push_back(male ? "m" : "f");
    genders_i[i] = male ? 0 : 1;
    cv::Mat rgb(H, W, CV_8UC3, const_cast<uint8_t*>(r.rgb.data())), bgr;
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    std::vector<uchar> jpg;
    MSHAPE_CHECK(cv::imencode(".jpg", bgr, jpg, {cv::IMWRITE_JPEG_QUALITY, 95}),
                 "write_pw3d_fixture: JPEG encoding failed");
    write_file_atomic(detail::join_path(root, name), jpg.data(), jpg.size());
  }

  io::Npz npz;
  npz["imgname"] = io::NpyArray::from_strings(imgnames);
  npz["center"] = io::NpyArray::from_tensor(center);
  if (opt.use_wh) {
    npz["wh"] = io::NpyArray::from_tensor(box);
  } else {
    npz["scale"] = io::NpyArray::from_tensor(box / 200.0);
  }
  npz["pose"] = io::NpyArray::from_tensor(poses);
  npz["shape"] = io::NpyArray::from_tensor(shapes);
  npz["gender"] = opt.gender_as_int ? io::NpyArray::from_tensor(genders_i)
                                    : io::NpyArray::from_strings(genders_s);
  if (opt.write_part) npz["part"] = io::NpyArray::from_tensor(part);
  io::save_npz(fx.npz_path, npz, true);

  // H36M joint order: pelvis, r-hip, r-knee, r-ankle, l-hip, l-knee, l-ankle,
  // spine, thorax, neck, head, l-shoulder, l-elbow, l-wrist, r-shoulder,
  // r-elbow, r-wrist -> SMPL chain joints.
  const std::vector<int64_t> smpl_of_h36m = {0,  2,  5,  8,  1,  4,  7,  3, 9,
                                             12, 15, 16, 18, 20, 17, 19, 21};
  const at::Tensor reg =
      model->data()
          .J_regressor.index_select(0, torch::tensor(smpl_of_h36m, torch::kInt64))
          .to(torch::kFloat64)
          .contiguous();
  io::save_npy(fx.regressor_path, io::NpyArray::from_tensor(reg));
  spdlog::debug("3dpw fixture: {} samples at {}", N, root);
  return fx;
}

}  // namespace mshape::data
