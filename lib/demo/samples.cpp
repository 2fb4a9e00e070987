#include "demo/samples.h"

#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <utility>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "body/model_data.h"
#include "core/error.h"
#include "core/fs.h"
#include "io/image.h"
#include "io/json_file.h"
#include "render/camera.h"
#include "render/rasterizer.h"
#include "render/shading.h"

namespace mshape::demo {

namespace {

// Axis-angle per chain joint in degrees (parent frame; rest axes x = the
// body's left, y up, z forward), as apps/render_body_pictures.cpp.
std::vector<float> pose_deg(std::initializer_list<std::pair<int, std::array<float, 3>>> rots) {
  std::vector<float> p(72, 0.f);
  for (const auto& [j, r] : rots)
    for (int c = 0; c < 3; ++c) p[3 * j + c] = r[c] * float(M_PI / 180);
  return p;
}

struct Shot {
  const char* name;
  std::vector<float> pose;  // [72], root first
};

std::vector<Shot> shots() {
  return {
      {"sample_1_front", pose_deg({{16, {0, 0, -68}},
                                   {17, {0, 0, 68}},
                                   {18, {0, -12, 0}},
                                   {19, {0, 12, 0}},
                                   {1, {0, 0, 6}},
                                   {2, {0, 0, -6}}})},
      {"sample_2_walk", pose_deg({{0, {0, 35, 0}},
                                  {1, {-30, 0, 0}},
                                  {4, {35, 0, 0}},
                                  {2, {18, 0, 0}},
                                  {5, {12, 0, 0}},
                                  {16, {20, 0, -66}},
                                  {17, {-20, 0, 66}},
                                  {18, {0, -25, 0}},
                                  {19, {0, 25, 0}}})},
      {"sample_3_side", pose_deg({{0, {0, 80, 0}},
                                  {16, {0, 0, 35}},
                                  {17, {0, 0, -35}},
                                  {12, {10, 0, 0}},
                                  {1, {0, 0, 4}},
                                  {2, {0, 0, -4}}})},
      {"sample_4_back", pose_deg({{0, {0, 155, 0}},
                                  {16, {0, 0, -48}},
                                  {17, {0, 0, 48}},
                                  {18, {0, -85, 0}},
                                  {19, {0, 85, 0}},
                                  {1, {0, 0, 10}},
                                  {2, {0, 0, -10}},
                                  {15, {0, 20, 0}}})},
  };
}

// Clothes by SMPL part (chain joint that skins the vertex).
std::array<float, 3> part_colour(int part) {
  switch (part) {
    case 3:
    case 6:
    case 9:
    case 13:
    case 14:
    case 16:
    case 17:  // shirt
      return {0.70f, 0.16f, 0.14f};
    case 0:
    case 1:
    case 2:
    case 4:
    case 5:  // trousers
      return {0.16f, 0.22f, 0.42f};
    case 7:
    case 8:
    case 10:
    case 11:  // shoes
      return {0.12f, 0.10f, 0.09f};
    default:  // neck, head, forearms, hands: skin
      return {0.87f, 0.67f, 0.54f};
  }
}

cv::Mat background(int w, int h) {
  cv::Mat bg(h, w, CV_8UC3);
  const int horizon = int(0.80 * h);
  for (int r = 0; r < h; ++r) {
    cv::Vec3b c;
    if (r < horizon) {
      const float t = float(r) / horizon;
      c = cv::Vec3b(uint8_t(205 - 25 * t), uint8_t(210 - 22 * t), uint8_t(200 - 10 * t));
    } else {
      const float t = float(r - horizon) / std::max(1, h - horizon);
      c = cv::Vec3b(uint8_t(150 - 30 * t), uint8_t(128 - 25 * t), uint8_t(104 - 20 * t));
    }
    for (int col = 0; col < w; ++col) bg.at<cv::Vec3b>(r, col) = c;
  }
  // Skirting board and a soft contact shadow.
  cv::rectangle(bg, {0, horizon - std::max(2, h / 60)}, {w, horizon}, cv::Scalar(235, 232, 225),
                -1);
  cv::Mat shadow = bg.clone();
  cv::ellipse(shadow, {w / 2, int(0.875 * h)}, {w / 5, h / 45}, 0, 0, 360, cv::Scalar(70, 60, 50),
              -1, cv::LINE_AA);
  cv::addWeighted(shadow, 0.45, bg, 0.55, 0, bg);
  return bg;
}

}  // namespace

SampleRender render_photo(body::BodyModelImpl& body, const PhotoShot& shot,
                          const SampleOptions& opt) {
  MSHAPE_CHECK(opt.width >= 64 && opt.height >= 64, "samples: image size must be >= 64 pixels");
  MSHAPE_CHECK(body.num_betas() <= 10, "samples: at most 10 betas");
  MSHAPE_CHECK(shot.pose.size() == 72, "samples: ", shot.name, ": pose must have 72 values, got ",
               shot.pose.size());
  torch::NoGradGuard no_grad;
  const auto parts_t = body::resolve_part_labels(body.data());
  const auto parts = parts_t.accessor<int64_t, 1>();
  const int64_t nv = body.num_vertices();
  const auto faces_t = body.faces().to(torch::kCPU, torch::kInt32).contiguous();
  const int32_t* faces = faces_t.data_ptr<int32_t>();
  const int64_t nf = faces_t.size(0);
  // Eyes and hair make the head read as a head.
  std::vector<int64_t> eye_ids;
  if (body::has_coco_face_vertex_ids(body.data())) {
    const auto ids = body::resolve_coco_face_vertex_ids(body.data());
    eye_ids = {ids[1].item<int64_t>(), ids[2].item<int64_t>()};
  }
  auto betas = torch::zeros({1, body.num_betas()}, torch::kFloat32);
  for (int64_t k = 0; k < body.num_betas(); ++k) betas[0][k] = shot.betas[size_t(k)];
  // Rendered at twice the size and area-downsampled (anti-aliasing, as a camera).
  const int ss = 2, W = opt.width * ss, H = opt.height * ss;
  // About 205 px per metre at 480 px: the body (~1.75 m) and raised hands fit.
  const double focal = 1.4 * opt.height * ss, depth = 3.3;
  const auto camera = render::Camera::centred(focal, W, H);
  const double t_cam[3] = {0.0, -0.28, depth};
  const cv::Mat bg = background(W, H);

  auto pose =
      torch::from_blob(const_cast<float*>(shot.pose.data()), {1, 72}, torch::kFloat32).clone();
  const auto o = body.forward(betas, pose.slice(1, 3), pose.slice(1, 0, 3));
  const auto vb = o.vertices[0].contiguous();
  const float* v = vb.data_ptr<float>();
  // Colours per vertex.
  const auto head = o.joints[0][15];
  const float hy = head[1].item<float>(), hz = head[2].item<float>();
  const float hx = head[0].item<float>();
  std::vector<float> rgb(3 * nv);
  for (int64_t i = 0; i < nv; ++i) {
    auto c = part_colour(int(parts[i]));
    if (parts[i] == 15 || parts[i] == 12) {
      // Hair: the top and back of the head in the head's own frame would be
      // exact; above the head joint and behind the face is close enough for
      // the small head rotations used here.
      const float dy = v[3 * i + 1] - hy;
      const float back =
          (v[3 * i] - hx) * std::sin(shot.pose[1]) + (v[3 * i + 2] - hz) * std::cos(shot.pose[1]);
      if (dy > 0.055f || (dy > -0.04f && back < -0.035f)) c = {0.20f, 0.13f, 0.08f};
    }
    for (int64_t e : eye_ids) {
      const float dx = v[3 * i] - v[3 * e], dy = v[3 * i + 1] - v[3 * e + 1],
                  dz = v[3 * i + 2] - v[3 * e + 2];
      if (dx * dx + dy * dy + dz * dz < 0.011f * 0.011f) c = {0.1f, 0.08f, 0.07f};
    }
    std::copy(c.begin(), c.end(), rgb.begin() + 3 * i);
  }
  std::vector<float> vc(3 * nv);
  render::cam_from_body(v, nv, t_cam, vc.data());
  render::Fragments frags;
  render::rasterize(camera, vc.data(), nv, faces, nf, {}, frags);
  render::ShadeOptions sh;
  sh.ambient = 0.38f;
  sh.diffuse = 0.62f;
  sh.light_dir = {0.45f, 0.55f, 1.f};
  const auto px =
      render::shade_lambert(frags, vc.data(), nv, faces, nf, sh, bg.ptr<uint8_t>(), rgb.data());
  cv::Mat big(H, W, CV_8UC3);
  std::copy(px.begin(), px.end(), big.ptr<uint8_t>());
  const auto sil = render::silhouette(frags);
  cv::Mat mbig(H, W, CV_8UC1);
  for (int64_t i = 0; i < frags.num_pixels(); ++i) mbig.ptr<uint8_t>()[i] = sil[i] ? 255 : 0;
  SampleRender r;
  r.name = shot.name;
  cv::resize(big, r.rgb, cv::Size(opt.width, opt.height), 0, 0, cv::INTER_AREA);
  cv::Mat msmall;
  cv::resize(mbig, msmall, cv::Size(opt.width, opt.height), 0, 0, cv::INTER_AREA);
  cv::threshold(msmall, r.mask, 127, 255, cv::THRESH_BINARY);
  // Part labels at the output size: the label of the face seen through the
  // top-left of each output pixel's ss x ss samples (the first vertex of the
  // face names its part; faces of SMPL-format models do not straddle parts by
  // more than a vertex ring, which a label map for visibility tolerates).
  r.parts = cv::Mat(opt.height, opt.width, CV_32SC1, cv::Scalar(-1));
  for (int row = 0; row < opt.height; ++row)
    for (int col = 0; col < opt.width; ++col) {
      const int32_t f = frags.face_id[size_t(row * ss) * W + size_t(col * ss)];
      if (f >= 0) r.parts.at<int32_t>(row, col) = int32_t(parts[faces[3 * f]]);
    }
  // COCO joints in output pixels (continuous frame: divide by the supersampling).
  const auto cj = o.coco_joints[0].contiguous();
  std::vector<float> cjc(17 * 3);
  render::cam_from_body(cj.data_ptr<float>(), 17, t_cam, cjc.data());
  for (int j = 0; j < 17; ++j) {
    double u, w;
    camera.project(cjc[3 * j], cjc[3 * j + 1], cjc[3 * j + 2], &u, &w);
    u /= ss;
    w /= ss;
    const bool in = u >= 0 && u < opt.width && w >= 0 && w < opt.height;
    r.joints[3 * j] = float(u);
    r.joints[3 * j + 1] = float(w);
    r.joints[3 * j + 2] = in ? 2.f : 0.f;
  }
  return r;
}

std::vector<SampleRender> render_sample_group(body::BodyModelImpl& body, const SampleOptions& opt) {
  std::vector<SampleRender> out;
  for (const auto& shot : shots()) out.push_back(render_photo(body, {shot.name, shot.pose, opt.betas}, opt));
  return out;
}

std::vector<std::string> write_sample_group(const std::string& out_dir,
                                            const std::vector<SampleRender>& renders) {
  std::vector<std::string> paths;
  nlohmann::json images = nlohmann::json::array(), annotations = nlohmann::json::array();
  int id = 0;
  for (const auto& r : renders) {
    ++id;
    cv::Mat bgr;
    cv::cvtColor(r.rgb, bgr, cv::COLOR_RGB2BGR);
    std::vector<uchar> jpg;
    MSHAPE_CHECK(cv::imencode(".jpg", bgr, jpg, {cv::IMWRITE_JPEG_QUALITY, 90}), out_dir, "/",
                 r.name, ".jpg: JPEG encoding failed");
    const std::string photo = out_dir + "/" + r.name + ".jpg";
    write_file_atomic(photo, jpg.data(), jpg.size());
    io::save_png(out_dir + "/masks/" + r.name + ".png", r.mask);
    nlohmann::json im;
    im["id"] = id;
    im["file_name"] = r.name + ".jpg";
    im["width"] = r.rgb.cols;
    im["height"] = r.rgb.rows;
    images.push_back(im);
    nlohmann::json a;
    nlohmann::json kp = nlohmann::json::array();
    int visible = 0;
    for (int k = 0; k < 17; ++k) {
      kp.push_back(double(std::round(r.joints[3 * k] * 100) / 100));
      kp.push_back(double(std::round(r.joints[3 * k + 1] * 100) / 100));
      kp.push_back(int(r.joints[3 * k + 2]));  // the COCO flag, 0 or 2
      visible += r.joints[3 * k + 2] > 0;
    }
    const cv::Rect box = cv::boundingRect(r.mask);
    a["id"] = id;
    a["image_id"] = id;
    a["category_id"] = 1;
    a["keypoints"] = std::move(kp);
    a["num_keypoints"] = visible;
    a["bbox"] = {box.x, box.y, box.width, box.height};
    a["area"] = cv::countNonZero(r.mask);
    a["iscrowd"] = 0;
    annotations.push_back(a);
    paths.push_back(photo);
  }
  nlohmann::json root;
  root["images"] = std::move(images);
  root["annotations"] = std::move(annotations);
  root["categories"] = nlohmann::json::array({{{"id", 1}, {"name", "person"}}});
  root["info"]["description"] =
      "mshape sample group: renders of one open body model subject (make_samples)";
  io::save_json_file(out_dir + "/annotations/keypoints.json", root);
  return paths;
}

}  // namespace mshape::demo
