// Rasteriser against analytic cases: exact coverage with the top-left rule,
// watertight shared edges, sphere silhouette area, occlusion and perspective-
// correct interpolation.
#include <catch2/catch.hpp>

#include <cmath>
#include <map>
#include <random>
#include <utility>
#include <vector>

#include "core/error.h"
#include "render/camera.h"
#include "render/rasterizer.h"
#include "render/shading.h"

namespace r = mshape::render;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Triangles given directly in pixel coordinates (u, v) at depth z: with
// f = z, cx = cy = 0 the camera maps X = u, Y = v at Z = z... we use f = 1,
// cx = cy = 0 and vertices (u*z, v*z, z).
struct PixelMesh {
  std::vector<float> v;
  std::vector<int32_t> f;
  int add(double u, double vv, double z = 1.0) {
    v.push_back(float(u * z));
    v.push_back(float(vv * z));
    v.push_back(float(z));
    return int(v.size() / 3 - 1);
  }
  void tri(int a, int b, int c) {
    f.push_back(a);
    f.push_back(b);
    f.push_back(c);
  }
};

r::Camera pixel_camera(int w, int h) {
  r::Camera c;
  c.fx = c.fy = 1.0;
  c.cx = c.cy = 0.0;
  c.width = w;
  c.height = h;
  return c;
}

r::Fragments raster(const r::Camera& cam, const PixelMesh& m, bool bary = true) {
  r::RasterOptions o;
  o.store_barycentrics = bary;
  r::Fragments fr;
  r::rasterize(cam, m.v.data(), int64_t(m.v.size() / 3), m.f.data(), int64_t(m.f.size() / 3), o,
               fr);
  return fr;
}

// Independent reference for one triangle's coverage: a pixel centre is inside
// if strictly inside, or on a top edge (horizontal, triangle below it in y-down
// coordinates) or a left edge (triangle to its right). Coordinates are exact
// multiples of 1/256, so doubles evaluate these exactly.
bool ref_inside(const double* a, const double* b, const double* c, double px, double py) {
  const double* p[3] = {a, b, c};
  double area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
  if (area == 0) return false;
  for (int k = 0; k < 3; ++k) {
    const double* e0 = p[k];
    const double* e1 = p[(k + 1) % 3];
    const double* o = p[(k + 2) % 3];
    double e = (e1[0] - e0[0]) * (py - e0[1]) - (e1[1] - e0[1]) * (px - e0[0]);
    double side = (e1[0] - e0[0]) * (o[1] - e0[1]) - (e1[1] - e0[1]) * (o[0] - e0[0]);
    if (e * side < 0) return false;
    if (e == 0) {
      bool owned;
      if (e0[1] == e1[1]) {
        owned = o[1] > e0[1];  // top edge: interior below
      } else {
        const double t = (o[1] - e0[1]) / (e1[1] - e0[1]);
        const double xline = e0[0] + t * (e1[0] - e0[0]);
        owned = o[0] > xline;  // left edge: interior to the right
      }
      if (!owned) return false;
    }
  }
  return true;
}

double snap(double x) { return std::round(x * 256.0) / 256.0; }

// Unit icosphere subdivided `levels` times, outward counter-clockwise faces.
void icosphere(int levels, std::vector<double>& verts, std::vector<int32_t>& faces) {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  verts = {-1, t,  0,  1, t, 0,  -1, -t, 0,  1, -t, 0, 0,  -1, t,  0,  1, t,
           0,  -1, -t, 0, 1, -t, t,  0,  -1, t, 0,  1, -t, 0,  -1, -t, 0, 1};
  faces = {0, 11, 5,  0, 5,  1, 0, 1, 7, 0, 7,  10, 0, 10, 11, 1, 5, 9, 5, 11,
           4, 11, 10, 2, 10, 7, 6, 7, 1, 8, 3,  9,  4, 3,  4,  2, 3, 2, 6, 3,
           6, 8,  3,  8, 9,  4, 9, 5, 2, 4, 11, 6,  2, 10, 8,  6, 7, 9, 8, 1};
  auto norm = [&](int i) {
    double* p = &verts[3 * i];
    double l = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    for (int k = 0; k < 3; ++k) p[k] /= l;
  };
  for (int i = 0; i < 12; ++i) norm(i);
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      auto key = std::make_pair(std::min(a, b), std::max(a, b));
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      for (int k = 0; k < 3; ++k) verts.push_back(0.5 * (verts[3 * a + k] + verts[3 * b + k]));
      int i = int(verts.size() / 3 - 1);
      norm(i);
      mid[key] = i;
      return i;
    };
    std::vector<int32_t> nf;
    for (size_t f = 0; f < faces.size(); f += 3) {
      int a = faces[f], b = faces[f + 1], c = faces[f + 2];
      int ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      for (int x : {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca}) nf.push_back(x);
    }
    faces = nf;
  }
}

}  // namespace

TEST_CASE("render: one triangle covers exactly the pixel centres inside it", "[render]") {
  // Right triangle (0,0),(8,0),(0,8): centres (c+.5, r+.5) with c+r+1 < 8 are
  // inside; those on the hypotenuse (a bottom-right edge) are not.
  PixelMesh m;
  m.tri(m.add(0, 0), m.add(8, 0), m.add(0, 8));
  r::Fragments fr = raster(pixel_camera(10, 10), m);
  int64_t expected = 0;
  for (int row = 0; row < 10; ++row)
    for (int col = 0; col < 10; ++col) {
      const bool in = col + row + 1 < 8;
      expected += in;
      CHECK((fr.face_id[row * 10 + col] == 0) == in);
    }
  CHECK(fr.coverage() == expected);
  CHECK(expected == 28);
}

TEST_CASE("render: square with corners on pixel centres follows the top-left rule", "[render]") {
  // Corners at pixel centres (2.5,2.5)..(6.5,6.5): left and top edges are
  // included, right and bottom excluded, so columns 2..5 x rows 2..5.
  for (bool flip : {false, true}) {
    PixelMesh m;
    int a = m.add(2.5, 2.5), b = m.add(6.5, 2.5), c = m.add(6.5, 6.5), d = m.add(2.5, 6.5);
    if (flip) {
      m.tri(a, b, d);
      m.tri(b, c, d);
    } else {
      m.tri(a, c, b);  // clockwise winding: must not matter without culling
      m.tri(a, d, c);
    }
    r::Fragments fr = raster(pixel_camera(10, 10), m);
    for (int row = 0; row < 10; ++row)
      for (int col = 0; col < 10; ++col) {
        const bool in = col >= 2 && col <= 5 && row >= 2 && row <= 5;
        INFO("flip " << flip << " row " << row << " col " << col);
        CHECK((fr.face_id[row * 10 + col] >= 0) == in);
      }
    CHECK(fr.coverage() == 16);
  }
}

TEST_CASE("render: random triangles match an independent coverage reference", "[render]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-4.0, 36.0);
  std::uniform_int_distribution<int> Ui(-4, 36);
  const int W = 32, H = 32;
  for (int trial = 0; trial < 300; ++trial) {
    double p[3][2];
    for (auto& q : p) {
      if (trial % 3 == 0) {  // half-integer coordinates: many centres exactly on edges
        q[0] = Ui(rng) + 0.5;
        q[1] = Ui(rng) + 0.5;
      } else {
        q[0] = snap(U(rng));
        q[1] = snap(U(rng));
      }
    }
    PixelMesh m;
    m.tri(m.add(p[0][0], p[0][1]), m.add(p[1][0], p[1][1]), m.add(p[2][0], p[2][1]));
    r::Fragments fr = raster(pixel_camera(W, H), m, false);
    for (int row = 0; row < H; ++row)
      for (int col = 0; col < W; ++col) {
        const bool in = ref_inside(p[0], p[1], p[2], col + 0.5, row + 0.5);
        if ((fr.face_id[row * W + col] == 0) != in) {
          FAIL("trial " << trial << " pixel (" << col << "," << row << ")");
        }
      }
  }
}

TEST_CASE("render: full-screen quad split in two covers every pixel exactly once", "[render]") {
  for (int size : {8, 17, 64}) {
    for (int diag = 0; diag < 2; ++diag) {
      const double S = size;
      // Rasterise each triangle alone and count how often each pixel is hit.
      std::vector<std::vector<double>> tris;
      if (diag == 0) {  // the diagonal y = x runs through pixel centres
        tris = {{0, 0, S, 0, S, S}, {0, 0, S, S, 0, S}};
      } else {
        tris = {{0, S, S, 0, S, S}, {0, S, 0, 0, S, 0}};
      }
      std::vector<int> hits(size * size, 0);
      for (auto& t : tris) {
        PixelMesh m;
        m.tri(m.add(t[0], t[1]), m.add(t[2], t[3]), m.add(t[4], t[5]));
        r::Fragments fr = raster(pixel_camera(size, size), m, false);
        for (int i = 0; i < size * size; ++i) hits[i] += fr.face_id[i] >= 0;
      }
      for (int i = 0; i < size * size; ++i) {
        INFO("size " << size << " diag " << diag << " pixel " << i);
        REQUIRE(hits[i] == 1);
      }
    }
  }
}

TEST_CASE("render: jittered triangle grid has no gaps and no double pixels", "[render]") {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> J(-0.45, 0.45);
  const int W = 40, H = 30, N = 9;  // (N+1)^2 grid points spanning beyond the image
  std::vector<double> gx((N + 1) * (N + 1)), gy((N + 1) * (N + 1));
  for (int i = 0; i <= N; ++i)
    for (int j = 0; j <= N; ++j) {
      double x = -2.0 + (W + 4.0) * j / N, y = -2.0 + (H + 4.0) * i / N;
      if (i > 0 && i < N && j > 0 && j < N) {
        x += J(rng) * (W + 4.0) / N;
        y += J(rng) * (H + 4.0) / N;
        if (rng() % 4 == 0) {  // some vertices exactly on pixel centres
          x = std::floor(x) + 0.5;
          y = std::floor(y) + 0.5;
        }
      }
      gx[i * (N + 1) + j] = snap(x);
      gy[i * (N + 1) + j] = snap(y);
    }
  std::vector<int> hits(W * H, 0);
  for (int i = 0; i < N; ++i)
    for (int j = 0; j < N; ++j) {
      int a = i * (N + 1) + j, b = a + 1, c = a + N + 1, d = c + 1;
      for (auto t : {std::vector<int>{a, b, d}, std::vector<int>{a, d, c}}) {
        PixelMesh m;
        m.tri(m.add(gx[t[0]], gy[t[0]]), m.add(gx[t[1]], gy[t[1]]), m.add(gx[t[2]], gy[t[2]]));
        r::Fragments fr = raster(pixel_camera(W, H), m, false);
        for (int p = 0; p < W * H; ++p) hits[p] += fr.face_id[p] >= 0;
      }
    }
  for (int p = 0; p < W * H; ++p) {
    INFO("pixel " << p);
    REQUIRE(hits[p] == 1);
  }
}

TEST_CASE("render: sphere silhouette area matches pi r^2 f^2 / z^2 within 1%", "[render]") {
  std::vector<double> sv;
  std::vector<int32_t> sf;
  icosphere(4, sv, sf);
  const double radius = 0.25, z = 5.0, f = 600.0;
  r::Camera cam = r::Camera::centred(f, 256, 256);
  std::vector<float> v(sv.size());
  for (size_t i = 0; i < sv.size(); i += 3) {
    v[i] = float(radius * sv[i]);
    v[i + 1] = float(radius * sv[i + 1]);
    v[i + 2] = float(radius * sv[i + 2] + z);
  }
  r::RasterOptions o;
  r::Fragments fr;
  r::rasterize(cam, v.data(), int64_t(v.size() / 3), sf.data(), int64_t(sf.size() / 3), o, fr);
  const double area = double(fr.coverage());
  const double approx = kPi * radius * radius * f * f / (z * z);
  // Exact perspective outline of a centred sphere: a circle of radius
  // f r / sqrt(z^2 - r^2).
  const double exact = kPi * radius * radius * f * f / (z * z - radius * radius);
  INFO("area " << area << " approx " << approx << " exact " << exact);
  CHECK(std::fabs(area - approx) / approx < 0.01);
  CHECK(std::fabs(area - exact) / exact < 0.01);

  // Depth at the centre pixel is the near surface, z - r (faceted: slightly more).
  const float dc = fr.depth[128 * 256 + 128];
  CHECK(dc == Approx(z - radius).margin(2e-3));
  // With back-face culling the silhouette is the same (closed convex mesh).
  o.cull_backfaces = true;
  r::Fragments fr2;
  r::rasterize(cam, v.data(), int64_t(v.size() / 3), sf.data(), int64_t(sf.size() / 3), o, fr2);
  CHECK(fr2.coverage() == fr.coverage());
}

TEST_CASE("render: nearer surface wins regardless of face order", "[render]") {
  for (int order = 0; order < 2; ++order) {
    PixelMesh m;
    // Square A (pixels 2..12) at z = 2, square B (pixels 6..16) at z = 3.
    auto square = [&](double x0, double x1, double z) {
      int a = m.add(x0, x0, z), b = m.add(x1, x0, z), c = m.add(x1, x1, z), d = m.add(x0, x1, z);
      m.tri(a, b, c);
      m.tri(a, c, d);
    };
    if (order == 0) {
      square(2, 12, 2.0);
      square(6, 16, 3.0);
    } else {
      square(6, 16, 3.0);
      square(2, 12, 2.0);
    }
    r::Fragments fr = raster(pixel_camera(20, 20), m);
    const int near_first = order == 0 ? 0 : 2;  // first face index of square A
    auto is_a = [&](int pix) {
      return fr.face_id[pix] == near_first || fr.face_id[pix] == near_first + 1;
    };
    // Overlap region (6..12): square A in front.
    CHECK(is_a(8 * 20 + 8));
    CHECK(fr.depth[8 * 20 + 8] == Approx(2.0f));
    // Only B: depth 3.
    CHECK_FALSE(is_a(14 * 20 + 14));
    CHECK(fr.depth[14 * 20 + 14] == Approx(3.0f));
    CHECK(fr.face_id[0] == -1);
    CHECK(std::isinf(fr.depth[0]));
  }
}

TEST_CASE("render: depth and attributes are perspective-correct on a tilted plane", "[render]") {
  // Plane Z = 2 + 0.5 X seen by a centred camera: a strongly non-affine
  // mapping from screen to surface.
  r::Camera cam = r::Camera::centred(100.0, 64, 64);
  std::vector<float> v;
  auto add = [&](double X, double Y) {
    v.push_back(float(X));
    v.push_back(float(Y));
    v.push_back(float(2.0 + 0.5 * X));
  };
  add(-1.5, -1.5);
  add(1.5, -1.5);
  add(1.5, 1.5);
  add(-1.5, 1.5);
  std::vector<int32_t> f = {0, 1, 2, 0, 2, 3};
  r::Fragments fr;
  r::rasterize(cam, v.data(), 4, f.data(), 2, r::RasterOptions{}, fr);
  // Vertex attribute = its camera X; interpolated it must equal the surface
  // point's X, which for pixel u satisfies X = (u - cx) Z / f, Z = 2 + 0.5 X.
  std::vector<float> attr = {v[0], v[3], v[6], v[9]};
  std::vector<float> xs = r::interpolate_vertex_attributes(fr, f.data(), 2, attr.data(), 4, 1);
  int checked = 0;
  for (int row = 0; row < 64; row += 5)
    for (int col = 0; col < 64; col += 5) {
      const int pix = row * 64 + col;
      if (fr.face_id[pix] < 0) continue;
      const double a = (col + 0.5 - cam.cx) / cam.fx;
      const double X = 2.0 * a / (1.0 - 0.5 * a);
      const double Z = 2.0 + 0.5 * X;
      CHECK(fr.depth[pix] == Approx(Z).epsilon(1e-5));
      // Vertices are snapped to 1/256 pixel, which moves the surface by ~1e-5 m.
      CHECK(xs[pix] == Approx(X).margin(1e-4));
      ++checked;
    }
  CHECK(checked > 50);
}

TEST_CASE("render: body frame convention puts the body upright, facing the camera", "[render]") {
  // Body frame: head up (+y), left hand at +x, nose towards +z.
  const float pts[3 * 3] = {0.f, 0.5f, 0.f, 0.8f, 0.f, 0.f, 0.f, 0.f, 0.1f};
  float cam_pts[9];
  const double t[3] = {0.0, -0.2, 2.5};
  r::cam_from_body(pts, 3, t, cam_pts);
  r::Camera cam = r::Camera::centred(300, 256, 256);
  double u, vv;
  cam.project(cam_pts[0], cam_pts[1], cam_pts[2], &u, &vv);
  CHECK(vv < 128);  // head above the centre
  cam.project(cam_pts[3], cam_pts[4], cam_pts[5], &u, &vv);
  CHECK(u > 128);            // body's left on the image right
  CHECK(cam_pts[8] < 2.5f);  // the front is nearer the camera
}

TEST_CASE("render: batch rasterisation is identical for any thread count", "[render]") {
  std::vector<double> sv;
  std::vector<int32_t> sf;
  icosphere(3, sv, sf);
  const int64_t V = int64_t(sv.size() / 3), F = int64_t(sf.size() / 3), B = 5;
  std::vector<float> v(B * V * 3);
  std::vector<r::Camera> cams;
  for (int64_t b = 0; b < B; ++b) {
    for (int64_t i = 0; i < V; ++i) {
      v[(b * V + i) * 3] = float(0.3 * sv[3 * i] + 0.05 * b);
      v[(b * V + i) * 3 + 1] = float(0.4 * sv[3 * i + 1]);
      v[(b * V + i) * 3 + 2] = float(0.3 * sv[3 * i + 2] + 2.0 + 0.1 * b);
    }
    cams.push_back(r::Camera::centred(200.0 + 10 * b, 64, 48));
  }
  auto one = r::rasterize_batch(cams, v.data(), B, V, sf.data(), F, r::RasterOptions{}, 1);
  auto three = r::rasterize_batch(cams, v.data(), B, V, sf.data(), F, r::RasterOptions{}, 3);
  for (int64_t b = 0; b < B; ++b) {
    CHECK(one[b].face_id == three[b].face_id);
    CHECK(one[b].depth == three[b].depth);
    CHECK(one[b].bary == three[b].bary);
    CHECK(one[b].coverage() > 100);
    CHECK(one[b].width == 64);
    CHECK(one[b].height == 48);
  }
  // Errors inside worker threads reach the caller.
  std::vector<int32_t> bad = sf;
  bad[0] = int32_t(V + 7);
  CHECK_THROWS_AS(r::rasterize_batch(cams, v.data(), B, V, bad.data(), F, r::RasterOptions{}, 2),
                  mshape::Error);
}

TEST_CASE("render: labels, silhouette, shading and vertex colours", "[render]") {
  PixelMesh m;
  // Left square (label 3) and right square (label 7), both at z = 2.
  int a = m.add(1, 1, 2), b = m.add(5, 1, 2), c = m.add(5, 5, 2), d = m.add(1, 5, 2);
  int e = m.add(9, 1, 2), g = m.add(9, 5, 2);
  m.tri(a, b, c);
  m.tri(a, c, d);
  m.tri(b, e, g);
  m.tri(b, g, c);
  r::Fragments fr = raster(pixel_camera(10, 8), m);
  std::vector<int32_t> vlab = {3, 3, 3, 3, 7, 7};
  // Per-face majority: face (b, e, g) has labels 3, 7, 7 → 7; (b, g, c) → 3.
  // Per-vertex nearest: pixels near e/g get 7.
  std::vector<int32_t> flab = r::face_labels_from_vertex_labels(vlab.data(), 6, m.f.data(), 4);
  CHECK(flab == std::vector<int32_t>{3, 3, 7, 3});
  std::vector<int32_t> custom = {3, 3, 7, 7};
  auto li = r::label_image(fr, custom.data(), 4);
  CHECK(li[2 * 10 + 2] == 3);
  CHECK(li[2 * 10 + 7] == 7);
  CHECK(li[0] == -1);
  auto lv = r::label_image_from_vertices(fr, m.f.data(), 4, vlab.data(), 6);
  CHECK(lv[2 * 10 + 8] == 7);
  CHECK(lv[2 * 10 + 2] == 3);
  auto sil = r::silhouette(fr);
  int64_t n1 = 0;
  for (size_t i = 0; i < sil.size(); ++i) {
    CHECK(sil[i] == (fr.face_id[i] >= 0 ? 1 : 0));
    n1 += sil[i];
  }
  CHECK(n1 == 32);  // 8 x 4 pixels

  // Constant vertex colour interpolates to that colour; background as given.
  std::vector<float> col(6 * 3, 0.5f);
  const float bg[3] = {0.f, 1.f, 0.f};
  auto rgb = r::interpolate_vertex_attributes(fr, m.f.data(), 4, col.data(), 6, 3, bg);
  CHECK(rgb[(2 * 10 + 3) * 3] == Approx(0.5f));
  CHECK(rgb[1] == 1.f);

  // Lambert: a plane facing the light is lit at ambient + diffuse.
  r::ShadeOptions so;
  so.colour = {1.f, 1.f, 1.f};
  so.light_dir = {0.f, 0.f, 1.f};
  so.ambient = 0.2f;
  so.diffuse = 0.5f;
  so.background = {0.f, 0.f, 1.f};
  auto img = r::shade_lambert(fr, m.v.data(), 6, m.f.data(), 4, so);
  CHECK(int(img[(2 * 10 + 3) * 3]) == int(std::lround(0.7 * 255)));
  CHECK(int(img[2]) == 255);  // background blue
  CHECK(int(img[0]) == 0);
  std::vector<uint8_t> bgimg(10 * 8 * 3, 9);
  so.smooth = false;
  auto img2 = r::shade_lambert(fr, m.v.data(), 6, m.f.data(), 4, so, bgimg.data());
  CHECK(int(img2[0]) == 9);
  CHECK(int(img2[(2 * 10 + 3) * 3]) == int(std::lround(0.7 * 255)));
  // Without barycentrics, smooth shading refuses clearly.
  r::Fragments nob = raster(pixel_camera(10, 8), m, false);
  CHECK_THROWS_AS(r::shade_lambert(nob, m.v.data(), 6, m.f.data(), 4, r::ShadeOptions{}),
                  mshape::Error);
}

TEST_CASE("render: back-face culling and near plane", "[render]") {
  // Counter-clockwise seen from the camera side (outward normal towards the
  // camera, i.e. -z): in camera coordinates (x right, y down) that is the
  // order (0,0) → (0,1) → (1,0) seen from behind... verify via the 3D rule.
  std::vector<float> v = {-1, -1, 2, 1, -1, 2, -1, 1, 2};
  std::vector<int32_t> f = {0, 1, 2};   // normal (2,0,0)x(0,2,0) = +z: faces away
  std::vector<int32_t> f2 = {0, 2, 1};  // normal -z: faces the camera
  r::Camera cam = r::Camera::centred(10, 16, 16);
  r::RasterOptions o;
  o.cull_backfaces = true;
  r::Fragments fr;
  r::rasterize(cam, v.data(), 3, f.data(), 1, o, fr);
  CHECK(fr.coverage() == 0);
  r::rasterize(cam, v.data(), 3, f2.data(), 1, o, fr);
  CHECK(fr.coverage() > 0);
  // A vertex behind the near plane drops the triangle.
  std::vector<float> vb = {-1, -1, 2, 1, -1, 2, -1, 1, -0.5f};
  r::rasterize(cam, vb.data(), 3, f2.data(), 1, r::RasterOptions{}, fr);
  CHECK(fr.coverage() == 0);
  // Bad camera is refused.
  r::Camera badcam = cam;
  badcam.width = 0;
  CHECK_THROWS_AS(r::rasterize(badcam, v.data(), 3, f.data(), 1, o, fr), mshape::Error);
}
