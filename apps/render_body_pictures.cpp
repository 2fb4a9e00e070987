// render_body_pictures: draws the documentation pictures of a body model
// (docs/images/open_body_*.png) with the project's own loader, LBS layer and
// rasteriser: the mean body and +-2 sigma along beta1..beta4 (front and side),
// skinning weights colour-coded, and a few posed bodies.
//
//   render_body_pictures [--model PATH] [--out-dir DIR] [--size N]
// A missing --model file is built first (as build_body_model would).
#include "core/torch_api.h"

#include <spdlog/spdlog.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "body/body_model.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "core/cli.h"
#include "core/log.h"
#include "io/image.h"
#include "render/camera.h"
#include "render/image_io.h"
#include "render/rasterizer.h"
#include "render/shading.h"

namespace {

using Image = std::vector<uint8_t>;

struct Scene {
  std::vector<int32_t> faces;
  int64_t num_faces = 0;
  int size = 384;
};

// Renders vertices [V,3] (body frame) rotated by `yaw_deg` about y, framed so
// a 1.9 m tall region around the body centre fills the tile.
Image render(const Scene& s, const at::Tensor& vertices, double yaw_deg,
             const std::vector<float>* vertex_rgb = nullptr) {
  auto v = vertices.to(torch::kFloat64).contiguous();
  const double a = yaw_deg * M_PI / 180;
  const auto R =
      torch::tensor({std::cos(a), 0.0, std::sin(a), 0.0, 1.0, 0.0, -std::sin(a), 0.0, std::cos(a)},
                    torch::kFloat64)
          .view({3, 3});
  v = torch::matmul(v, R.t()).to(torch::kFloat32).contiguous();
  const int64_t V = v.size(0);
  std::vector<float> cam(V * 3);
  const double dist = 5.0, centre_y = -0.3;
  const double t[3] = {0.0, centre_y, dist};
  mshape::render::cam_from_body(v.data_ptr<float>(), V, t, cam.data());
  const auto camera = mshape::render::Camera::centred(s.size * dist / 1.95, s.size, s.size);
  mshape::render::Fragments frags;
  mshape::render::rasterize(camera, cam.data(), V, s.faces.data(), s.num_faces, {}, frags);
  mshape::render::ShadeOptions sh;
  return mshape::render::shade_lambert(frags, cam.data(), V, s.faces.data(), s.num_faces, sh,
                                       nullptr, vertex_rgb ? vertex_rgb->data() : nullptr);
}

void save_grid(const std::string& path, const std::vector<Image>& tiles, int size, int cols) {
  int w = 0, h = 0;
  const auto grid = mshape::render::tile_grid(tiles, size, size, cols, 4, {200, 200, 200}, &w, &h);
  mshape::io::save_png(path, grid.data(), w, h, 3);
  spdlog::info("wrote {} ({}x{})", path, w, h);
}

// 24 distinguishable part colours (golden-angle hues, alternating lightness).
std::array<float, 3> part_colour(int j) {
  const double hue = std::fmod(j * 137.508, 360.0) / 60.0;
  const double c = (j % 2) ? 0.75 : 0.9, x = c * (1 - std::abs(std::fmod(hue, 2.0) - 1));
  std::array<double, 3> rgb{};
  const int sector = static_cast<int>(hue);
  const std::array<std::array<double, 3>, 6> table = {
      {{c, x, 0}, {x, c, 0}, {0, c, x}, {0, x, c}, {x, 0, c}, {c, 0, x}}};
  rgb = table[sector % 6];
  const double m = (j % 3 == 0) ? 0.1 : 0.2;
  return {float(rgb[0] + m), float(rgb[1] + m), float(rgb[2] + m)};
}

at::Tensor pose_from(std::initializer_list<std::pair<int, std::array<double, 3>>> rots) {
  auto p = torch::zeros({72}, torch::kFloat64);
  const double d = M_PI / 180;
  for (const auto& [j, r] : rots)
    for (int c = 0; c < 3; ++c) p[3 * j + c] = r[c] * d;
  return p;
}

}  // namespace

int main(int argc, char** argv) {
  mshape::Cli cli("render_body_pictures",
                  "Draws the body model pictures of docs/ (mean, shape directions, "
                  "skinning weights, poses).");
  std::string model_path = mshape::body::kDefaultBodyModelPath;
  std::string out_dir = "docs/images";
  std::string prefix = "open_body";
  int size = 384;
  cli.add_option("--model", model_path, "SMPL-format npz (built if missing)")->type_name("PATH");
  cli.add_option("--out-dir", out_dir, "folder for the PNG files")->type_name("DIR");
  cli.add_option("--prefix", prefix, "file name prefix")->type_name("NAME");
  cli.add_option("--size", size, "tile size in pixels");
  cli.parse_or_exit(argc, argv);
  try {
    mshape::init_logging(mshape::LogOptions());
    if (!std::filesystem::exists(model_path)) {
      spdlog::info("{} not found: building the open body model", model_path);
      mshape::body::save_open_body_model(model_path, mshape::body::build_open_body_model());
    }
    const auto data = mshape::body::load_body_model(model_path, 10);
    mshape::body::BodyModelOptions bopt;
    bopt.coco_joints = false;
    mshape::body::BodyModel layer(data, bopt);
    layer->to(torch::kFloat64);
    Scene scene;
    scene.size = size;
    const auto faces = data.faces.to(torch::kInt32).contiguous();
    scene.num_faces = faces.size(0);
    scene.faces.assign(faces.data_ptr<int32_t>(), faces.data_ptr<int32_t>() + faces.numel());
    auto tpose = [&](const at::Tensor& betas) {
      return layer->tpose(betas.view({1, 10})).vertices[0];
    };
    const auto zero = torch::zeros({10}, torch::kFloat64);

    // Mean body: front, side, back.
    const auto mean = tpose(zero);
    save_grid(out_dir + "/" + prefix + "_mean.png",
              {render(scene, mean, 0), render(scene, mean, 90), render(scene, mean, 180)}, size, 3);

    // Shape directions: rows beta1..beta4; columns -2, 0, +2 (front), -2, 0, +2 (side).
    std::vector<Image> tiles;
    for (int k = 0; k < 4; ++k) {
      std::vector<at::Tensor> vs;
      for (double s : {-2.0, 0.0, 2.0}) {
        auto b = zero.clone();
        b[k] = s;
        vs.push_back(tpose(b));
      }
      for (const auto& v : vs) tiles.push_back(render(scene, v, 0));
      for (const auto& v : vs) tiles.push_back(render(scene, v, 90));
    }
    save_grid(out_dir + "/" + prefix + "_betas.png", tiles, size, 6);

    // Skinning weights: each vertex coloured by the weight-blend of its
    // joints' colours (hard part borders would show as sharp colour steps).
    const auto W = data.weights.to(torch::kFloat64).contiguous();
    const int64_t V = W.size(0);
    std::vector<float> rgb(V * 3, 0.f);
    auto wa = W.accessor<double, 2>();
    for (int64_t v = 0; v < V; ++v)
      for (int j = 0; j < 24; ++j) {
        const auto c = part_colour(j);
        for (int ch = 0; ch < 3; ++ch) rgb[3 * v + ch] += float(wa[v][j]) * c[ch];
      }
    save_grid(out_dir + "/" + prefix + "_weights.png",
              {render(scene, mean, 0, &rgb), render(scene, mean, 180, &rgb),
               render(scene, mean, 90, &rgb)},
              size, 3);

    // Posed bodies (axis-angle in the parent frame; rest axes x = body's left,
    // y up, z forward).
    const std::vector<at::Tensor> poses = {
        pose_from({{16, {0, 0, -70}}, {17, {0, 0, 70}}}),
        pose_from({{1, {-35, 0, 0}},
                   {4, {45, 0, 0}},
                   {2, {20, 0, 0}},
                   {5, {10, 0, 0}},
                   {16, {0, 0, -65}},
                   {17, {0, 0, 65}},
                   {18, {0, -30, 0}},
                   {19, {0, 30, 0}}}),
        pose_from({{1, {-90, 0, 0}},
                   {2, {-90, 0, 0}},
                   {4, {90, 0, 0}},
                   {5, {90, 0, 0}},
                   {16, {0, 0, -50}},
                   {17, {0, 0, 50}},
                   {18, {0, -90, 0}},
                   {19, {0, 90, 0}}}),
        pose_from({{16, {0, 0, 60}},
                   {17, {0, 0, -60}},
                   {12, {15, 0, 0}},
                   {15, {0, 30, 0}},
                   {6, {0, 0, 15}},
                   {1, {0, 0, 25}},
                   {2, {0, 0, -10}}}),
    };
    tiles.clear();
    std::vector<Image> side;
    const std::array<double, 4> beta1 = {0.0, 1.5, -1.5, 0.0};
    const std::array<double, 4> beta2 = {0.0, 1.0, 1.0, -1.5};
    for (size_t i = 0; i < poses.size(); ++i) {
      auto b = zero.clone();
      b[0] = beta1[i];
      b[1] = beta2[i];
      const auto pose = poses[i].view({1, 72});
      const auto out = layer->forward(b.view({1, 10}), pose.slice(1, 3), pose.slice(1, 0, 3));
      tiles.push_back(render(scene, out.vertices[0], 0));
      side.push_back(render(scene, out.vertices[0], 60));
    }
    tiles.insert(tiles.end(), side.begin(), side.end());
    save_grid(out_dir + "/" + prefix + "_posed.png", tiles, size, 4);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "render_body_pictures: %s\n", e.what());
    return 1;
  }
  return 0;
}
