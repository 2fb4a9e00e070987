// The npz pose source with the dataset's own global orientation: files that
// hold γ in the camera frame (SPIN-style npz, SSP-3D) are converted back to
// the body frame the generator uses (synth/pose.h, global_orient_frame).
#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <cmath>

#include "body/body_model.h"
#include "common/test_support.h"
#include "geometry/rotation.h"
#include "io/npy.h"
#include "testing/figure_model.h"
#include "synth/generator.h"
#include "synth/pose.h"

namespace s = mshape::synth;

namespace {

// Known body-frame poses: θ from the built-in sampler, γ over the whole
// circle of yaw with leans, plus γ = 0 (upright, facing the camera) and a
// half turn.
at::Tensor body_frame_poses(int n) {
  s::PoseSampler sampler;
  s::GlobalOrientOptions go;
  go.pitch_std = 0.3;
  go.roll_std = 0.2;
  at::Tensor poses = torch::zeros({n, s::kPoseDim}, torch::kFloat64);
  for (int r = 0; r < n; ++r) {
    mshape::Rng rng(17, 0, uint64_t(r));
    float p[s::kPoseDim];
    sampler.sample(rng, p);
    s::sample_global_orient(go, rng, p);
    if (r == 0) p[0] = p[1] = p[2] = 0.f;
    if (r == 1) {
      p[0] = p[2] = 0.f;
      p[1] = float(M_PI - 0.01);
    }
    for (int i = 0; i < s::kPoseDim; ++i) poses[r][i] = double(p[i]);
  }
  return poses;
}

// The datasets' convention (data/ssp3d.h, testing/fixtures.h), computed with
// lib/geometry independently of the code under test: R_cam = R_x(π)·R_body.
at::Tensor to_camera_frame(const at::Tensor& poses_body) {
  namespace g = mshape::geometry;
  const auto flip = torch::diag(torch::tensor({1.0, -1.0, -1.0}, torch::kFloat64));
  const auto r_cam = torch::matmul(flip, g::axis_angle_to_matrix(poses_body.slice(1, 0, 3)));
  at::Tensor out = poses_body.clone();
  out.slice(1, 0, 3).copy_(g::matrix_to_axis_angle(r_cam));
  return out;
}

// Row of `poses` whose θ equals pose[3..72) as loaded (float32 of the file's values).
int row_of(const at::Tensor& poses, const float* pose) {
  for (int64_t r = 0; r < poses.size(0); ++r) {
    bool eq = true;
    for (int i = 3; i < s::kPoseDim && eq; ++i) eq = pose[i] == float(poses[r][i].item<double>());
    if (eq) return int(r);
  }
  return -1;
}

}  // namespace

TEST_CASE("synth: npz poses in the camera frame give back the body-frame γ", "[synth]") {
  mshape::test::TempDir dir("mshape_pose_npz");
  const int n = 12;
  const at::Tensor body = body_frame_poses(n);
  const at::Tensor cam = to_camera_frame(body);
  // The file really is in the camera frame: γ = 0 in the body frame is R_x(π) there.
  CHECK(std::abs(std::abs(cam[0][0].item<double>()) - M_PI) < 1e-12);
  mshape::io::Npz npz;
  npz["poses"] = mshape::io::NpyArray::from_tensor(cam);
  mshape::io::save_npz(dir.sub("poses.npz"), npz);

  s::NpzPoseOptions o;
  o.path = dir.sub("poses.npz");
  o.keep_global_orient = true;
  CHECK(o.global_orient_frame == s::OrientFrame::kCamera);  // the default: what SPIN-style files hold
  s::NpzPoseSource src(o);
  mshape::Rng rng(5);
  int seen = 0;
  for (int k = 0; k < 60; ++k) {
    float pose[s::kPoseDim];
    src.sample(rng, pose);
    const int r = row_of(body, pose);
    REQUIRE(r >= 0);
    for (int i = 0; i < 3; ++i) CHECK(std::abs(pose[i] - body[r][i].item<double>()) < 1e-6);
    seen |= 1 << r;
  }
  CHECK(__builtin_popcount(unsigned(seen)) >= n - 2);  // most rows were drawn

  // "body": the file's γ is used as it is.
  o.global_orient_frame = s::OrientFrame::kBody;
  s::NpzPoseSource as_is(o);
  float pose[s::kPoseDim];
  as_is.sample(rng, pose);
  const int r = row_of(cam, pose);
  REQUIRE(r >= 0);
  for (int i = 0; i < 3; ++i) CHECK(pose[i] == float(cam[r][i].item<double>()));
  // The in-memory constructor converts the same way.
  o.global_orient_frame = s::OrientFrame::kCamera;
  o.path.clear();
  const at::Tensor camf = cam.to(torch::kFloat).contiguous();
  s::NpzPoseSource mem(
      std::vector<float>(camf.data_ptr<float>(), camf.data_ptr<float>() + camf.numel()), o);
  mem.sample(rng, pose);
  const int rm = row_of(body, pose);
  REQUIRE(rm >= 0);
  for (int i = 0; i < 3; ++i) CHECK(std::abs(pose[i] - body[rm][i].item<double>()) < 1e-6);
  // Unknown frames are refused naming the key.
  CHECK_THROWS_WITH(mshape::parse_enum<s::OrientFrame>("world", "global_orient_frame"),
                    Catch::Contains("expected one of camera, body"));
}

TEST_CASE("synth: flip_global_orient_frame is R_x(pi) times the rotation, and an involution",
          "[synth]") {
  namespace g = mshape::geometry;
  torch::manual_seed(4);
  const auto aa = torch::randn({20, 3}, torch::kFloat64);
  const auto flip = torch::diag(torch::tensor({1.0, -1.0, -1.0}, torch::kFloat64));
  for (int64_t i = 0; i < aa.size(0); ++i) {
    double in[3], out[3], back[3];
    for (int k = 0; k < 3; ++k) in[k] = aa[i][k].item<double>();
    s::flip_global_orient_frame(in, out);
    s::flip_global_orient_frame(out, back);
    const auto r_out =
        g::axis_angle_to_matrix(torch::tensor({out[0], out[1], out[2]}, torch::kFloat64));
    const auto r_in = g::axis_angle_to_matrix(aa[i]);
    CHECK((r_out - torch::matmul(flip, r_in)).abs().max().item<double>() < 1e-12);
    const auto r_back =
        g::axis_angle_to_matrix(torch::tensor({back[0], back[1], back[2]}, torch::kFloat64));
    CHECK((r_back - r_in).abs().max().item<double>() < 1e-12);
  }
  double zero[3] = {0, 0, 0}, out[3];
  s::flip_global_orient_frame(zero, out);
  CHECK(std::abs(out[0] - M_PI) < 1e-12);
  CHECK(out[1] == 0.0);
  CHECK(out[2] == 0.0);
}

TEST_CASE("synth: bodies from a camera-frame npz come out upright", "[synth]") {
  // End to end through the generator: γ = 0 and small leans in the body
  // frame, stored in the camera frame; the heads must be above the ankles in
  // the image (the frame mix-up turned them upside down).
  mshape::test::TempDir dir("mshape_pose_npz");
  at::Tensor body = body_frame_poses(6);
  for (int r = 0; r < 6; ++r) {
    float go[3];
    s::yaw_pitch_roll_to_axis_angle(0.4 * r - 1.0, 0.1, -0.05, go);
    for (int k = 0; k < 3; ++k) body[r][k] = double(go[k]);
  }
  mshape::io::Npz npz;
  npz["poses"] = mshape::io::NpyArray::from_tensor(to_camera_frame(body));
  mshape::io::save_npz(dir.sub("poses.npz"), npz);

  s::FigureModelOptions fo;
  fo.num_vertices = 1200;
  mshape::body::BodyModel model(s::make_figure_model(fo), mshape::body::BodyModelOptions{});
  model->to(torch::kFloat);
  s::SynthOptions so;
  so.encoding.resolution = 64;
  so.pose_source = s::PoseSourceKind::kNpz;
  so.pose_npz.path = dir.sub("poses.npz");
  so.pose_npz.keep_global_orient = true;
  so.crop.crop_prob = so.crop.extreme_crop_prob = 0;
  s::SynthGenerator gen(so, model);
  const auto batch = gen.generate(0, 8);
  const auto records = gen.generate_records(0, 8);
  for (int i = 0; i < 8; ++i) {
    const auto& rec = records[size_t(i)];
    const int r = row_of(body, rec.pose.data());
    REQUIRE(r >= 0);
    for (int k = 0; k < 3; ++k) {
      CHECK(std::abs(rec.pose[size_t(k)] - body[r][k].item<double>()) < 1e-6);
      CHECK(batch.global_orient[i][k].item<float>() == rec.pose[size_t(k)]);
    }
    const auto& j = rec.frame.joints;  // (u, v) pixels; COCO 0 nose, 15/16 ankles
    CHECK(j[2 * 0 + 1] < 0.5f * (j[2 * 15 + 1] + j[2 * 16 + 1]));
  }
}
