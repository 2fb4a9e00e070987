// The demo's fit measure (demo/fit.h): known answers on an exact
// weak-perspective render, on a pinhole render through the front end's crop
// (encoding::make_proxy, the samples' camera), and for a shifted camera.

#include <catch2/catch.hpp>

#include "core/torch_api.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>

#include <opencv2/imgproc.hpp>

#include "body/body_model.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "common/open_body.h"
#include "encoding/proxy.h"
#include "demo/figures.h"
#include "demo/fit.h"
#include "render/camera.h"
#include "render/rasterizer.h"

namespace fs = std::filesystem;

namespace {

mshape::body::BodyModel& body_model() { return mshape::test::open_body_model(); }

// The samples' subject with the arms lowered by 1.2 rad (so limbs are not one
// pixel thin at 96²). Body frame.
mshape::body::BodyOutput subject() {
  auto betas = torch::zeros({1, 10});
  betas[0][0] = 0.6;
  betas[0][1] = -0.4;
  auto pose = torch::zeros({1, 69});
  pose[0][47] = -1.2;  // left shoulder (joint 16) about z: arm down
  pose[0][50] = 1.2;   // right shoulder (joint 17)
  return body_model()->forward(betas, pose, torch::zeros({1, 3}));
}

at::Tensor faces() { return body_model()->faces().to(torch::kInt32).contiguous(); }

mshape::encoding::Proxy exact_proxy(const mshape::body::BodyOutput& b, const float cam[3], int R) {
  return mshape::test::exact_proxy(b, cam, R, faces());
}

}  // namespace

TEST_CASE("fit measure: the true camera fits exactly, a shifted one by s·δ/2", "[demo][fit]") {
  torch::NoGradGuard ng;
  const auto b = subject();
  REQUIRE(b.coco_joints.defined());
  const float cam[3] = {0.85f, 0.03f, 0.12f};
  const int R = 96;
  auto proxy = exact_proxy(b, cam, R);
  // A joint the front end did not keep is ignored wherever it lies.
  proxy.visible[3] = 0;
  proxy.joints[6] = -500;
  const auto c = torch::tensor({cam[0], cam[1], cam[2]});
  const auto f = mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces(), c, proxy);
  CHECK(f.joint_count == 16);
  // The training's projection (geometry::weak_perspective_project) agrees with
  // the overlay's view to float precision.
  CHECK(f.joint_distance < 1e-5);
  CHECK(f.silhouette_iou == 1.0);
  // Shifting tx by δ moves every joint by s·δ·R/2 crop pixels: s·δ/2 of the side.
  const float d = 0.1f;
  const auto shifted = torch::tensor({cam[0], cam[1] + d, cam[2]});
  const auto g = mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces(), shifted, proxy);
  CHECK(g.joint_distance == Approx(cam[0] * d / 2).epsilon(1e-4));
  CHECK(g.silhouette_iou < 0.95);
  CHECK(g.silhouette_iou > 0.2);
  // A camera that puts the mesh elsewhere overlaps nothing.
  const auto away = mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces(),
                                              torch::tensor({cam[0], 5.f, 0.f}), proxy);
  CHECK(away.silhouette_iou == 0.0);
  // No kept joint: no distance. No body-model COCO joints: the same.
  proxy.visible.fill(0);
  const auto none = mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces(), c, proxy);
  CHECK(none.joint_count == 0);
  CHECK(std::isnan(none.joint_distance));
  const auto nococo = mshape::demo::fit_measure(at::Tensor(), b.vertices[0], faces(), c, proxy);
  CHECK(std::isnan(nococo.joint_distance));
  CHECK(nococo.silhouette_iou == 1.0);
  // Group means leave NaNs out and add the counts.
  const auto m = mshape::demo::mean_fit({f, g, none});
  CHECK(m.joint_count == 32);
  CHECK(m.joint_distance == Approx((f.joint_distance + g.joint_distance) / 2));
  CHECK(m.silhouette_iou == Approx((f.silhouette_iou + g.silhouette_iou + 1.0) / 3));
  CHECK(std::isnan(mshape::demo::mean_fit({}).joint_distance));
  // Contract violations are errors.
  CHECK_THROWS(mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces(),
                                         torch::tensor({-1.f, 0.f, 0.f}), proxy));
  CHECK_THROWS(mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0].to(torch::kFloat64),
                                         faces(), c, proxy));
  CHECK_THROWS(mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], faces().to(torch::kInt64),
                                         c, proxy));
}

TEST_CASE("fit measure: a pinhole render through the front end's crop fits its camera",
          "[demo][fit]") {
  // The samples' camera (demo/samples.cpp): focal 1.4·H, the body 3.3 m away,
  // 0.28 m above the axis; exact mask and keypoints through encoding::make_proxy
  // with the test front end's crop (1.2 x the mask's box), as the files front
  // end does. Its weak-perspective equivalent at the body's depth:
  // n = 2·(scale·(f·X/Z0 + c) + offset)/R − 1, so s = 2·scale·f/(R·Z0) and
  // t = (2·(scale·c + offset)/R − 1)/s (+ the body's offset in y).
  torch::NoGradGuard ng;
  const auto b = subject();
  const int W = 480, H = 480, R = 96;
  const double focal = 1.4 * H, Z0 = 3.3, t_cam[3] = {0.0, -0.28, Z0};
  const auto camera = mshape::render::Camera::centred(focal, W, H);
  const auto v = b.vertices[0].contiguous();
  const int64_t nv = v.size(0);
  std::vector<float> vc(size_t(3 * nv));
  mshape::render::cam_from_body(v.data_ptr<float>(), nv, t_cam, vc.data());
  const auto f = faces();
  mshape::render::Fragments frags;
  mshape::render::RasterOptions ro;
  ro.store_barycentrics = false;
  mshape::render::rasterize(camera, vc.data(), nv, f.data_ptr<int32_t>(), f.size(0), ro, frags);
  cv::Mat mask(H, W, CV_8UC1);
  for (int64_t i = 0; i < frags.num_pixels(); ++i) mask.data[i] = frags.face_id[i] >= 0 ? 255 : 0;
  const auto j = b.coco_joints[0].contiguous();
  float jc[17 * 3], j3[17 * 3];
  mshape::render::cam_from_body(j.data_ptr<float>(), 17, t_cam, jc);
  for (int k = 0; k < 17; ++k) {
    double u, w;
    camera.project(jc[3 * k], jc[3 * k + 1], jc[3 * k + 2], &u, &w);
    j3[3 * k] = float(u);
    j3[3 * k + 1] = float(w);
    j3[3 * k + 2] = 0.9f;
  }
  const cv::Rect box = cv::boundingRect(mask);
  mshape::encoding::ProxyEncoding po;
  po.resolution = R;
  const auto crop = mshape::encoding::square_crop(box.x + 0.5 * box.width, box.y + 0.5 * box.height,
                                              1.2 * std::max(box.width, box.height), R);
  const auto proxy = mshape::encoding::make_proxy(mask, j3, crop, po);
  const double s = 2 * crop.scale * focal / (R * Z0);
  const double tx = (2 * (crop.scale * camera.cx + crop.offset_x) / R - 1) / s;
  const double ty = t_cam[1] + (2 * (crop.scale * camera.cy + crop.offset_y) / R - 1) / s;
  const auto cam = torch::tensor({float(s), float(tx), float(ty)});
  const auto fit = mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], f, cam, proxy);
  CHECK(fit.joint_count == 17);
  CHECK(fit.joint_distance < 0.005);  // perspective vs weak perspective only
  CHECK(fit.silhouette_iou > 0.9);
  // Half a metre's shift of tx: every joint s·0.5/2 of the side away (to the
  // perspective residual), and the silhouettes overlap far less.
  const auto shifted = torch::tensor({float(s), float(tx + 0.5), float(ty)});
  const auto g = mshape::demo::fit_measure(b.coco_joints[0], b.vertices[0], f, shifted, proxy);
  CHECK(g.joint_distance == Approx(s * 0.25).margin(0.005));
  CHECK(g.silhouette_iou < 0.5);
  INFO("pinhole render: joint distance " << fit.joint_distance << ", IoU " << fit.silhouette_iou
                                         << "; shifted " << g.joint_distance << ", "
                                         << g.silhouette_iou);
  CHECK(true);
}
