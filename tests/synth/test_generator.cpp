// Generator and producer on the procedural capsule figure (SMPL format, built
// in-test), at low resolution so the suite stays quick.
#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>

#include "body/body_model.h"
#include "core/error.h"
#include "io/npy.h"
#include "render/camera.h"
#include "render/rasterizer.h"
#include "figure_body.h"
#include "testing/figure_model.h"
#include "synth/generator.h"
#include "synth/pose.h"

namespace s = mshape::synth;
namespace b = mshape::body;

namespace {

using mshape::synth::test::figure_model;

s::SynthOptions small_options(int res = 64) {
  s::SynthOptions o;
  o.encoding.resolution = res;
  o.seed = 11;
  return o;
}

// The library's clean set, but with the vertex noise kept (these tests check it).
s::SynthOptions clean(s::SynthOptions o) {
  const double noise = o.vertex_noise;
  o = s::clean_options(o);
  o.vertex_noise = noise;
  return o;
}

bool same(const at::Tensor& a, const at::Tensor& c) {
  return a.sizes() == c.sizes() && a.dtype() == c.dtype() && torch::equal(a, c);
}

class ThrowingPoses : public s::PoseSource {
 public:
  void sample(mshape::Rng& rng, float* pose) const override {
    for (int i = 0; i < s::kPoseDim; ++i) pose[i] = 0.f;
    if (rng.uniform() < 0.3) mshape::fail("pose source failed on purpose");
  }
  std::string describe() const override { return "throwing"; }
};

}  // namespace

TEST_CASE("synth: capsule figure model is a valid SMPL-size body", "[synth]") {
  b::BodyModelData d = s::make_figure_model();
  CHECK(d.num_vertices() == 6890);
  CHECK(d.num_faces() > 13000);
  CHECK(d.num_faces() < 14000);
  CHECK(d.part_labels.defined());
  CHECK_NOTHROW(b::validate_body_model(d, "figure"));
  // T-pose render in front of the camera: ~1.7 m tall, upright, facing it.
  b::BodyModel m(d, b::BodyModelOptions{});
  m->to(torch::kFloat);
  auto out = m->tpose(torch::zeros({1, 10}));
  at::Tensor v = out.vertices[0].contiguous();
  const double height = (v.select(1, 1).max() - v.select(1, 1).min()).item<double>();
  CHECK(height == Approx(1.75).margin(0.1));
  std::vector<float> cam(v.data_ptr<float>(), v.data_ptr<float>() + v.numel());
  const double t[3] = {0, -0.2, 2.5};
  mshape::render::cam_from_body(cam.data(), d.num_vertices(), t, cam.data());
  at::Tensor f = d.faces.to(torch::kInt).contiguous();
  mshape::render::Fragments fr;
  mshape::render::RasterOptions ro;
  ro.cull_backfaces = true;  // outward winding: culling must not change the silhouette
  mshape::render::rasterize(mshape::render::Camera::centred(300, 256, 256), cam.data(),
                            d.num_vertices(), f.data_ptr<int32_t>(), d.num_faces(), ro, fr);
  mshape::render::Fragments fr2;
  ro.cull_backfaces = false;
  mshape::render::rasterize(mshape::render::Camera::centred(300, 256, 256), cam.data(),
                            d.num_vertices(), f.data_ptr<int32_t>(), d.num_faces(), ro, fr2);
  CHECK(fr.coverage() == fr2.coverage());
  CHECK(fr.coverage() > 5000);
}

TEST_CASE("synth: generated batch has the documented shapes and ranges", "[synth]") {
  auto gen = std::make_shared<s::SynthGenerator>(small_options(), figure_model());
  s::SynthBatch bt = gen->generate(0, 5);
  CHECK(bt.proxy.sizes() == at::IntArrayRef({5, 18, 64, 64}));
  CHECK(bt.pose.sizes() == at::IntArrayRef({5, 69}));
  CHECK(bt.betas.sizes() == at::IntArrayRef({5, 10}));
  CHECK(bt.global_orient.sizes() == at::IntArrayRef({5, 3}));
  CHECK(bt.joints2d.sizes() == at::IntArrayRef({5, 17, 2}));
  CHECK(bt.visibility.sizes() == at::IntArrayRef({5, 17}));
  CHECK(bt.proxy.dtype() == torch::kFloat);
  at::Tensor sil = bt.proxy.select(1, 0);
  CHECK(((sil == 0) | (sil == 1)).all().item<bool>());
  CHECK(bt.proxy.max().item<float>() <= 1.0f);
  CHECK(bt.proxy.min().item<float>() >= 0.0f);
  // Visible joints lie inside [-1, 1].
  at::Tensor vis = bt.visibility > 0.5;
  at::Tensor inside = (bt.joints2d.abs() <= 1.0).all(2);
  CHECK((inside | ~vis).all().item<bool>());
  // β spread close to std 1.5 over many samples.
  s::SynthBatch big = gen->generate(100, 60, 2);
  CHECK(big.betas.std().item<double>() == Approx(1.5).margin(0.2));
}

TEST_CASE("synth: heatmap peaks sit on the projected joints", "[synth]") {
  s::SynthOptions o = clean(small_options(128));
  auto gen = std::make_shared<s::SynthGenerator>(o, figure_model());
  auto recs = gen->generate_records(0, 6);
  int checked = 0;
  for (auto& r : recs) {
    for (int k = 0; k < s::kNumCoco; ++k) {
      if (!r.frame.visible[k]) continue;
      const float* hm = r.proxy.data() + size_t(1 + k) * 128 * 128;
      int arg = 0;
      for (int i = 1; i < 128 * 128; ++i)
        if (hm[i] > hm[arg]) arg = i;
      const double pu = arg % 128 + 0.5, pv = arg / 128 + 0.5;
      CHECK(std::fabs(pu - r.frame.joints[2 * k]) <= 1.0);
      CHECK(std::fabs(pv - r.frame.joints[2 * k + 1]) <= 1.0);
      ++checked;
    }
  }
  CHECK(checked > 60);
  // Batch targets equal the records' joints, normalised as 2j/W - 1.
  s::SynthBatch bt = gen->generate(0, 6);
  for (int i = 0; i < 6; ++i)
    for (int k = 0; k < s::kNumCoco; ++k) {
      CHECK(bt.joints2d[i][k][0].item<float>() ==
            Approx(2.0 * recs[i].frame.joints[2 * k] / 128 - 1).margin(1e-6));
      CHECK(bt.visibility[i][k].item<float>() == float(recs[i].frame.visible[k]));
    }
}

TEST_CASE("synth: clean samples keep the rendered silhouette and left is left", "[synth]") {
  s::SynthOptions o = clean(small_options(128));
  o.pose_sampler.global_orient.yaw_min = o.pose_sampler.global_orient.yaw_max = 0.0;
  o.pose_sampler.global_orient.pitch_std = o.pose_sampler.global_orient.roll_std = 0.0;
  auto gen = std::make_shared<s::SynthGenerator>(o, figure_model());
  auto recs = gen->generate_records(0, 8);
  for (auto& r : recs) {
    CHECK(r.frame.silhouette == r.clean_silhouette);
    CHECK(r.frame.occluders.empty());
    // Facing the camera: the person's left shoulder/hip appear on the image right.
    CHECK(r.frame.joints[2 * 5] > r.frame.joints[2 * 6]);
    CHECK(r.frame.joints[2 * 11] > r.frame.joints[2 * 12]);
    // Head above the ankles (y down).
    CHECK(r.frame.joints[1] < r.frame.joints[2 * 15 + 1]);
    // The nose pixel is on the silhouette when in frame.
    const int u = int(r.frame.joints[0]), v = int(r.frame.joints[1]);
    if (u >= 0 && u < 128 && v >= 0 && v < 128) {
      int near = 0;
      for (int y = std::max(0, v - 2); y <= std::min(127, v + 2); ++y)
        for (int x = std::max(0, u - 2); x <= std::min(127, u + 2); ++x)
          near += r.frame.silhouette[y * 128 + x];
      CHECK(near > 0);
    }
  }
}

TEST_CASE("synth: joints outside an extreme crop are invisible", "[synth]") {
  s::SynthOptions o = small_options(64);
  o.crop.extreme_crop_prob = 1.0;
  o.crop.crop_prob = 0.0;
  auto gen = std::make_shared<s::SynthGenerator>(o, figure_model());
  s::SynthBatch bt = gen->generate(0, 16, 2);
  at::Tensor outside = (bt.joints2d.abs() >= 1.0).any(2);
  CHECK(outside.sum().item<int64_t>() > 16);  // crops do push joints out
  CHECK((bt.visibility.masked_select(outside) == 0).all().item<bool>());
  // Their heatmaps are empty.
  for (int i = 0; i < 16; ++i)
    for (int k = 0; k < 17; ++k)
      if (bt.visibility[i][k].item<float>() == 0.f && !(o.augment.lr_swap_prob > 0))
        CHECK(bt.proxy[i][1 + k].sum().item<float>() == 0.f);
}

TEST_CASE("synth: samples are identical for any thread and worker count", "[synth]") {
  auto gen = std::make_shared<s::SynthGenerator>(small_options(64), figure_model());
  s::SynthBatch a = gen->generate(40, 6, 1);
  s::SynthBatch c = gen->generate(40, 6, 3);
  CHECK(same(a.proxy, c.proxy));
  CHECK(same(a.joints2d, c.joints2d));
  CHECK(same(a.visibility, c.visibility));
  CHECK(same(a.pose, c.pose));
  CHECK(same(a.betas, c.betas));
  // Different seed, different data.
  s::SynthOptions o2 = small_options(64);
  o2.seed = 12;
  s::SynthGenerator g2(o2, figure_model());
  CHECK_FALSE(same(g2.generate(40, 6).proxy, a.proxy));

  s::ProducerOptions p1;
  p1.batch_size = 4;
  p1.num_batches = 5;
  p1.num_workers = 1;
  s::ProducerOptions p2 = p1;
  p2.num_workers = 2;
  p2.prefetch = 2;
  std::vector<s::SynthBatch> one, two;
  {
    s::SynthProducer prod(gen, p1);
    s::SynthBatch bt;
    while (prod.next(bt)) one.push_back(bt);
  }
  {
    s::SynthProducer prod(gen, p2);
    s::SynthBatch bt;
    while (prod.next(bt)) two.push_back(bt);
  }
  REQUIRE(one.size() == 5);
  REQUIRE(two.size() == 5);
  for (size_t i = 0; i < 5; ++i) {
    CHECK(one[i].first_index == int64_t(i) * 4);
    CHECK(two[i].first_index == int64_t(i) * 4);
    CHECK(same(one[i].proxy, two[i].proxy));
    CHECK(same(one[i].joints2d, two[i].joints2d));
    CHECK(same(one[i].visibility, two[i].visibility));
    CHECK(same(one[i].betas, two[i].betas));
  }
  // And equal to a direct call for the same indices.
  CHECK(same(one[2].proxy, gen->generate(8, 4).proxy));
}

TEST_CASE("synth: producer propagates worker errors and shuts down cleanly", "[synth]") {
  auto gen = std::make_shared<s::SynthGenerator>(small_options(32), figure_model(1200),
                                                 std::make_shared<ThrowingPoses>());
  s::ProducerOptions p;
  p.batch_size = 8;
  p.num_workers = 2;
  s::SynthProducer prod(gen, p);
  s::SynthBatch bt;
  CHECK_THROWS_WITH(
      [&] {
        for (int i = 0; i < 10; ++i) prod.next(bt);
      }(),
      Catch::Contains("pose source failed on purpose"));
  // Endless producer destroyed while its workers wait on a full queue.
  auto ok = std::make_shared<s::SynthGenerator>(small_options(32), figure_model(1200));
  s::ProducerOptions q;
  q.batch_size = 2;
  q.num_workers = 2;
  q.prefetch = 1;
  {
    s::SynthProducer prod2(ok, q);
    CHECK(prod2.next(bt));
    CHECK(bt.first_index == 0);
    CHECK(prod2.next(bt));
    CHECK(bt.first_index == 2);
  }
}

TEST_CASE("synth: npz pose source", "[synth]") {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("mshape_synth_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "poses.npz").string();
  at::Tensor poses = torch::randn({4, 72}, torch::kFloat64) * 0.2;
  mshape::io::Npz npz;
  npz["poses"] = mshape::io::NpyArray::from_tensor(poses);
  npz["fnames"] = mshape::io::NpyArray::from_strings({"a.png", "b.png", "c.png", "d.png"});
  mshape::io::save_npz(path, npz);
  s::NpzPoseOptions o;
  o.path = path;
  s::NpzPoseSource src(o);
  CHECK(src.size() == 4);
  CHECK(src.fnames().at(2) == "c.png");
  mshape::Rng rng(9);
  float pose[72];
  src.sample(rng, pose);
  // Body joints come from one of the rows.
  bool found = false;
  for (int r = 0; r < 4; ++r) {
    bool eq = true;
    for (int i = 3; i < 72; ++i) eq = eq && pose[i] == float(poses[r][i].item<double>());
    found = found || eq;
  }
  CHECK(found);
  // Kept global orientation, used as stored when the file is in the body frame
  // (camera-frame files: test_pose_npz.cpp).
  o.keep_global_orient = true;
  o.global_orient_frame = s::OrientFrame::kBody;
  s::NpzPoseSource keep(o);
  keep.sample(rng, pose);
  bool row_match = false;
  for (int r = 0; r < 4; ++r) row_match = row_match || pose[0] == float(poses[r][0].item<double>());
  CHECK(row_match);
  // A generator fed from the file.
  s::SynthOptions so = small_options(32);
  so.pose_source = s::PoseSourceKind::kNpz;
  so.pose_npz.path = path;
  s::SynthGenerator g(so, figure_model(1200));
  CHECK(g.generate(0, 2).size() == 2);
  // Wrong shape is refused naming the file and key.
  mshape::io::Npz bad;
  bad["poses"] = mshape::io::NpyArray::from_tensor(torch::zeros({3, 70}));
  mshape::io::save_npz((dir / "bad.npz").string(), bad);
  o.path = (dir / "bad.npz").string();
  CHECK_THROWS_WITH(s::NpzPoseSource(o), Catch::Contains("bad.npz") && Catch::Contains("poses"));
  fs::remove_all(dir);
}

TEST_CASE("synth: pose sampler stays within the joint limits", "[synth]") {
  s::PoseSampler ps;
  const auto& lim = s::joint_limits();
  for (int fam = 0; fam < s::kNumPoseFamilies; ++fam) {
    for (int i = 0; i < 50; ++i) {
      mshape::Rng rng(uint64_t(fam * 1000 + i));
      double e[s::kSmplJoints][3];
      ps.sample_euler(s::PoseFamily(fam), rng, e);
      for (int j = 1; j < s::kSmplJoints; ++j)
        for (int k = 0; k < 3; ++k) {
          CHECK(e[j][k] >= lim[j].lo[k]);
          CHECK(e[j][k] <= lim[j].hi[k]);
        }
    }
  }
  // Mirror symmetry of the limits (right = left with ay, az negated).
  CHECK(lim[17].lo[2] == -lim[16].hi[2]);
  CHECK(lim[2].hi[2] == -lim[1].lo[2]);
  // Euler conversion: R_x(a) R_y(b) R_z(c) as axis-angle equals the product.
  float aa[3];
  s::euler_xyz_to_axis_angle(0.3, -0.4, 0.5, aa);
  auto rod = [](const float* r) {
    at::Tensor v = torch::tensor({double(r[0]), double(r[1]), double(r[2])});
    const double th = v.norm().item<double>();
    at::Tensor k = v / th;
    at::Tensor K = torch::zeros({3, 3}, torch::kFloat64);
    K[0][1] = -k[2];
    K[0][2] = k[1];
    K[1][0] = k[2];
    K[1][2] = -k[0];
    K[2][0] = -k[1];
    K[2][1] = k[0];
    return torch::eye(3, torch::kFloat64) + std::sin(th) * K + (1 - std::cos(th)) * K.mm(K);
  };
  const float ax[3] = {0.3f, 0, 0}, ay[3] = {0, -0.4f, 0}, az[3] = {0, 0, 0.5f};
  at::Tensor expect = rod(ax).mm(rod(ay)).mm(rod(az));
  CHECK(torch::allclose(rod(aa), expect, 1e-5, 1e-6));
  // Sampled global orientation covers the full circle of yaw.
  s::GlobalOrientOptions go;
  int back = 0;
  for (int i = 0; i < 200; ++i) {
    mshape::Rng rng(i);
    float g[3];
    s::sample_global_orient(go, rng, g);
    const double th = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    back += th > 2.5;
  }
  CHECK(back > 10);
}

TEST_CASE("synth: augmentations fire at their configured rates", "[synth]") {
  s::SynthOptions o = small_options(32);
  auto gen = std::make_shared<s::SynthGenerator>(o, figure_model(1200));
  const int N = 400;
  auto recs = gen->generate_records(0, N, 2);
  double half = 0, box = 0, parts = 0, removed = 0, swapped = 0, crop = 0, extreme = 0;
  for (auto& r : recs) {
    for (auto& q : r.frame.occluders) {
      const bool is_half =
          (q.x1 - q.x0) * (q.y1 - q.y0) == 32 * 16 && (q.x1 - q.x0 == 32 || q.y1 - q.y0 == 32);
      (is_half ? half : box) += 1;
    }
    for (auto x : r.frame.removed_parts) parts += x;
    for (auto x : r.frame.removed_joints) removed += x;
    for (auto x : r.frame.swapped_pairs) swapped += x;
    crop += r.crop_mode == 1;
    extreme += r.crop_mode == 2;
  }
  INFO("half " << half << " box " << box << " parts " << parts << " removed " << removed
               << " swapped " << swapped << " crop " << crop << " extreme " << extreme);
  // Binomial counts within ~4 standard deviations of their means.
  auto near = [](double count, double n, double p) {
    return std::fabs(count - n * p) <= 4.0 * std::sqrt(n * p * (1 - p)) + 1;
  };
  CHECK(near(half, N, 0.05));
  CHECK(near(box, N, 0.5));
  CHECK(near(parts, N * 24, 0.1));
  CHECK(near(removed, N * 17, 0.1));
  CHECK(near(swapped, N * 6, 0.1));
  CHECK(near(crop, N, 0.3));
  CHECK(near(extreme, N, 0.1));
}

TEST_CASE("synth: a supersampled silhouette is the covered fraction of each pixel", "[synth]") {
  auto model = figure_model();
  auto o1 = clean(small_options(32));
  auto o4 = o1;
  o4.encoding.supersample = 4;
  s::SynthBatch hard = s::SynthGenerator(o1, model).generate(0, 3);
  s::SynthBatch soft = s::SynthGenerator(o4, model).generate(0, 3);
  // Same bodies, poses, cameras and targets; only channel 0 differs.
  CHECK(same(hard.betas, soft.betas));
  CHECK(same(hard.joints2d, soft.joints2d));
  CHECK(torch::allclose(hard.proxy.slice(1, 1), soft.proxy.slice(1, 1)));
  at::Tensor sh = hard.proxy.select(1, 0), ss = soft.proxy.select(1, 0);
  CHECK(ss.min().item<float>() >= 0.f);
  CHECK(ss.max().item<float>() <= 1.f);
  // Fractions of 1/16 appear on the outline ...
  at::Tensor partial = (ss > 0) & (ss < 1);
  CHECK(partial.sum().item<int64_t>() > 20);
  CHECK(((ss * 16).round() - ss * 16).abs().max().item<float>() < 1e-4f);
  // ... and the covered area agrees with the 0/1 render's to a few per cent.
  for (int i = 0; i < 3; ++i) {
    const double a1 = sh[i].sum().item<double>(), a4 = ss[i].sum().item<double>();
    CHECK(a4 == Approx(a1).epsilon(0.08));
  }
}

TEST_CASE("synth: clean_options keeps the bodies and cameras, drops the corruptions", "[synth]") {
  s::SynthOptions o = small_options(32);
  o.crop.crop_prob = 0.5;
  o.crop.extreme_crop_prob = 0.5;
  const s::SynthOptions c = s::clean_options(o);
  CHECK(c.vertex_noise == 0);
  CHECK(c.crop.crop_prob == 0);
  CHECK(c.crop.extreme_crop_prob == 0);
  CHECK(c.augment.part_occlusion_prob == 0);
  CHECK(c.augment.occlusion_box_prob == 0);
  CHECK(c.augment.half_image_prob == 0);
  CHECK(c.augment.joint_removal_prob == 0);
  CHECK(c.augment.joint_noise == 0);
  CHECK(c.augment.lr_swap_prob == 0);
  CHECK(c.seed == o.seed);
  CHECK_NOTHROW(c.check());
  const auto model = figure_model(1200);
  const auto a = s::SynthGenerator(o, model).generate_records(0, 6);
  const auto k = s::SynthGenerator(c, model).generate_records(0, 6);
  bool any_cropped = false;
  for (size_t i = 0; i < a.size(); ++i) {
    CHECK(a[i].betas == k[i].betas);
    CHECK(a[i].pose == k[i].pose);
    for (int j = 0; j < 3; ++j) CHECK(a[i].cam_t[j] == k[i].cam_t[j]);
    CHECK(k[i].crop_mode == 0);
    CHECK(k[i].frame.occluders.empty());
    CHECK(k[i].frame.silhouette == k[i].clean_silhouette);
    any_cropped = any_cropped || a[i].crop_mode != 0;
  }
  CHECK(any_cropped);
}
