// Training framing = inference framing (issue #14 point 4): the files front
// end on a rendered photo and the generator with synth.framing, given the same
// body and camera (zero jitter), make the same crop.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <memory>

#include "core/torch_api.h"
#include <opencv2/core.hpp>

#include <unistd.h>

#include "io/image.h"
#include "io/json_file.h"
#include "proxy/front_end.h"
#include "render/camera.h"
#include "render/rasterizer.h"
#include "synth/generator.h"
#include "testing/figure_model.h"

using namespace mshape;
namespace fs = std::filesystem;

namespace {

class OnePose : public synth::PoseSource {
 public:
  explicit OnePose(std::array<float, 3> g, float elbow) : g_(g), elbow_(elbow) {}
  void sample(Rng&, float* pose) const override {
    for (int i = 0; i < synth::kPoseDim; ++i) pose[i] = 0.f;
    for (int i = 0; i < 3; ++i) pose[i] = g_[i];
    pose[3 * 18 + 1] = -elbow_;  // left elbow flexion (ay < 0), joint 18
    pose[3 * 19 + 1] = elbow_;   // right elbow
  }
  std::string describe() const override { return "one pose"; }

 private:
  std::array<float, 3> g_;
  float elbow_;
};

}  // namespace

TEST_CASE("framing: generator and files front end make the same crop of one body", "[proxy]") {
  const int R = 128;
  synth::FigureModelOptions fo;
  fo.num_vertices = 6890;
  body::BodyModel model(synth::make_figure_model(fo), body::BodyModelOptions{});
  model->to(torch::kFloat);

  synth::SynthOptions o = synth::clean_options(synth::SynthOptions{});
  o.encoding.resolution = R;
  o.camera.t_mean = {0.05, -0.28, 2.4};  // the box (x 1.2) about the photo's size
  o.camera.t_var = {0, 0, 0};
  o.framing.enabled = true;
  o.framing.scale_jitter = 0;
  o.framing.centre_jitter = 0;
  auto poses = std::make_shared<OnePose>(std::array<float, 3>{0.1f, 0.6f, 0.05f}, 1.0f);
  synth::SynthGenerator gen(o, model, poses);
  const synth::SampleRecord rec = gen.generate_records(0, 1)[0];

  // The photo the front end sees: the same body, camera draw (R x R, focal
  // 300 px at 256², principal point at the centre), rendered unframed.
  at::Tensor pose = torch::from_blob(const_cast<float*>(rec.pose.data()), {1, 72}).clone();
  at::Tensor betas = torch::zeros({1, model->num_betas()});
  for (size_t k = 0; k < rec.betas.size(); ++k) betas[0][int64_t(k)] = rec.betas[k];
  body::BodyOutput out;
  {
    at::NoGradGuard ng;
    out = model->forward(betas, pose.slice(1, 3).contiguous(), pose.slice(1, 0, 3).contiguous());
  }
  const int64_t V = model->num_vertices();
  std::vector<float> vcam(size_t(V) * 3), jcam(17 * 3);
  render::cam_from_body(out.vertices.contiguous().data_ptr<float>(), V, rec.cam_t, vcam.data());
  render::cam_from_body(out.coco_joints.contiguous().data_ptr<float>(), 17, rec.cam_t, jcam.data());
  const render::Camera base = render::Camera::centred(300.0 * R / 256.0, R, R);
  const at::Tensor f = model->faces().to(at::kInt).contiguous();
  render::RasterOptions ropt;
  render::Fragments frags;
  render::rasterize(base, vcam.data(), V, f.data_ptr<int32_t>(), f.size(0), ropt, frags);
  cv::Mat mask(R, R, CV_8UC1);
  int64_t inside = 0, border = 0;
  for (int y = 0; y < R; ++y)
    for (int x = 0; x < R; ++x) {
      const bool on = frags.face_id[size_t(y) * R + x] >= 0;
      mask.at<uint8_t>(y, x) = on ? 255 : 0;
      inside += on;
      border += on && (x == 0 || y == 0 || x == R - 1 || y == R - 1);
    }
  REQUIRE(inside > 1000);
  REQUIRE(border == 0);  // the whole body is in the photo (no canvas growth)

  const std::string dir =
      (fs::temp_directory_path() / ("mshape_framing_" + std::to_string(::getpid()))).string();
  fs::create_directories(dir + "/masks");
  io::save_png(dir + "/masks/body.png", mask);
  nlohmann::json kp = nlohmann::json::array();
  for (int k = 0; k < 17; ++k) {
    double u, v;
    base.project(jcam[3 * k], jcam[3 * k + 1], jcam[3 * k + 2], &u, &v);
    kp.push_back(u), kp.push_back(v), kp.push_back(2);
  }
  nlohmann::json coco;
  coco["images"] = nlohmann::json::array({{{"id", 1}, {"file_name", "body.png"}}});
  coco["annotations"] = nlohmann::json::array({{{"image_id", 1}, {"keypoints", kp}}});
  io::save_json_file(dir + "/coco.json", coco);

  proxy::FrontEndOptions fe_opt;
  fe_opt.type = mshape::proxy::FrontEndType::kFiles;
  fe_opt.proxy.bbox_scale = o.framing.bbox_scale;
  fe_opt.files.keypoints = dir + "/coco.json";
  fe_opt.files.masks = dir + "/masks";
  const auto fe = proxy::make_front_end(fe_opt, o.encoding);
  const proxy::FrontEndResult res =
      fe->process(cv::Mat(R, R, CV_8UC3, cv::Scalar(0, 0, 0)), "body.png");
  fs::remove_all(dir);

  // The same crop transform (photo pixels -> crop pixels).
  const encoding::CropTransform& a = res.proxy.crop;
  const encoding::CropTransform& b = rec.framing;
  CHECK(a.resolution == b.resolution);
  CHECK(std::abs(a.scale - b.scale) < 1e-6);
  CHECK(std::abs(a.offset_x - b.offset_x) < 1e-6);
  CHECK(std::abs(a.offset_y - b.offset_y) < 1e-6);
  CHECK(b.scale != 1.0);
  // The same joints in the crop.
  for (int k = 0; k < 34; ++k) CHECK(std::abs(res.proxy.joints[k] - rec.frame.joints[k]) < 1e-3);
  // The same silhouette channel, up to the outline: the generator renders the
  // framed camera directly, the front end resamples the photo's mask
  // (bilinear, 0.5 threshold, encoding/proxy.h), so pixels within 2 px of the
  // outline can differ (thin parts such as hands by up to 2 px after
  // resampling), and so can a sub-pixel gap of the photo (between the legs)
  // that resampling keeps open; a handful of pixels at most.
  const float* sf = res.proxy.data.data();
  int64_t both = 0, either = 0, off_outline = 0;
  const auto& sg = rec.frame.silhouette;
  auto at = [&](int x, int y) {
    return sg[size_t(std::clamp(y, 0, R - 1)) * R + size_t(std::clamp(x, 0, R - 1))];
  };
  for (int y = 0; y < R; ++y)
    for (int x = 0; x < R; ++x) {
      const bool p = sf[y * R + x] > 0.5f, g = sg[size_t(y) * R + x] != 0;
      both += p && g;
      either += p || g;
      if (p != g) {
        bool outline = false;
        for (int dy = -2; dy <= 2; ++dy)
          for (int dx = -2; dx <= 2; ++dx) outline |= (at(x + dx, y + dy) != 0) != g;
        off_outline += !outline;
      }
    }
  const double iou = double(both) / double(either);
  INFO("silhouette IoU " << iou << ", " << either - both << " differing pixels (" << off_outline
                         << " beyond 2 px of the outline), crop scale " << b.scale);
  CHECK(iou > 0.95);
  CHECK(off_outline <= either / 200);
}
