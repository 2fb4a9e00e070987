#include "render/rasterizer.h"

#include <algorithm>
#include <atomic>
#include <cassert>
#include <cmath>
#include <exception>
#include <mutex>
#include <thread>

#include "core/error.h"

namespace mshape::render {

namespace {

// Sub-pixel precision: vertices are snapped to 1/kSub pixel. Pixel centres sit
// at integer + 1/2, i.e. kSub*col + kSub/2 in fixed point, so edge functions at
// sample points are exact integers.
constexpr int kSubBits = 8;
constexpr int64_t kSub = int64_t(1) << kSubBits;
constexpr int64_t kHalf = kSub / 2;
// Vertices beyond this many pixels are rejected so that edge-function products
// ((2^20 * 2^8)^2 * 2 = 2^57) fit in int64.
constexpr double kGuardPixels = double(1 << 20);

struct ScreenVertex {
  int64_t x, y;  // fixed point, 1/kSub pixel
  float inv_z;   // 1 / camera z
  bool valid;
};

int64_t floor_div(int64_t a, int64_t b) {  // b > 0
  int64_t q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}

// Top-left rule for an edge a→b of a triangle whose interior has positive edge
// functions (see rasterize). In y-down pixel coordinates such an edge is a top
// edge when it runs horizontally to the right (dy == 0, dx > 0) and a left edge
// when it runs upwards (dy < 0). The bias makes E >= 0 the inclusion test for
// top-left edges and E > 0 for the others; a shared edge is traversed in
// opposite directions by its two triangles, so exactly one of them owns it.
int64_t edge_bias(int64_t ax, int64_t ay, int64_t bx, int64_t by) {
  int64_t dx = bx - ax, dy = by - ay;
  bool top_left = dy < 0 || (dy == 0 && dx > 0);
  return top_left ? 0 : -1;
}

}  // namespace

void Camera::check() const {
  MSHAPE_CHECK(width > 0 && height > 0, "render::Camera: image size must be positive, got ", width,
               "x", height);
  MSHAPE_CHECK(fx > 0 && fy > 0 && std::isfinite(fx) && std::isfinite(fy),
               "render::Camera: focal lengths must be positive, got fx=", fx, " fy=", fy);
  MSHAPE_CHECK(std::isfinite(cx) && std::isfinite(cy),
               "render::Camera: principal point not finite");
}

void cam_from_body(const float* points_body, int64_t n, const double t_cam[3], float* points_cam) {
  for (int64_t i = 0; i < n; ++i) {
    const float x = points_body[3 * i], y = points_body[3 * i + 1], z = points_body[3 * i + 2];
    points_cam[3 * i] = float(double(x) + t_cam[0]);
    points_cam[3 * i + 1] = float(-double(y) + t_cam[1]);
    points_cam[3 * i + 2] = float(-double(z) + t_cam[2]);
  }
}

void RasterOptions::check() const {
  MSHAPE_CHECK(near > 0 && std::isfinite(near), "near: must be > 0, got ", near);
}

int64_t Fragments::coverage() const {
  int64_t n = 0;
  for (int32_t f : face_id) n += f >= 0;
  return n;
}

void rasterize(const Camera& camera, const float* vertices_cam, int64_t num_vertices,
               const int32_t* faces, int64_t num_faces, const RasterOptions& options,
               Fragments& out) {
  camera.check();
  MSHAPE_CHECK(num_vertices >= 0 && num_faces >= 0, "render::rasterize: negative sizes");
  MSHAPE_CHECK(num_faces < (int64_t(1) << 31), "render::rasterize: too many faces");
  const int W = camera.width, H = camera.height;
  const int64_t npix = int64_t(W) * H;
  out.width = W;
  out.height = H;
  out.face_id.assign(npix, -1);
  out.depth.assign(npix, std::numeric_limits<float>::infinity());
  if (options.store_barycentrics) {
    out.bary.assign(npix * 3, 0.f);
  } else {
    out.bary.clear();
  }

  // Project every vertex once. The scratch buffer is per thread and reused:
  // fresh large allocations page-fault on every call, which dominated the cost.
  thread_local std::vector<ScreenVertex> sv;
  sv.resize(num_vertices);
  for (int64_t i = 0; i < num_vertices; ++i) {
    const double X = vertices_cam[3 * i], Y = vertices_cam[3 * i + 1], Z = vertices_cam[3 * i + 2];
    ScreenVertex& s = sv[i];
    s.valid = Z >= options.near && std::isfinite(X) && std::isfinite(Y) && std::isfinite(Z);
    if (!s.valid) continue;
    double u, v;
    camera.project(X, Y, Z, &u, &v);
    if (!(std::fabs(u) < kGuardPixels && std::fabs(v) < kGuardPixels)) {
      s.valid = false;
      continue;
    }
    s.x = std::llround(u * kSub);
    s.y = std::llround(v * kSub);
    s.inv_z = float(1.0 / Z);
  }

  int32_t* face_id = out.face_id.data();
  float* depth = out.depth.data();
  float* bary = options.store_barycentrics ? out.bary.data() : nullptr;

  for (int64_t f = 0; f < num_faces; ++f) {
    int32_t idx[3] = {faces[3 * f], faces[3 * f + 1], faces[3 * f + 2]};
    for (int k = 0; k < 3; ++k) {
      MSHAPE_CHECK(idx[k] >= 0 && idx[k] < num_vertices, "render::rasterize: face ", f,
                   " has vertex index ", idx[k], " outside [0,", num_vertices, ")");
    }
    const ScreenVertex* p[3] = {&sv[idx[0]], &sv[idx[1]], &sv[idx[2]]};
    if (!p[0]->valid || !p[1]->valid || !p[2]->valid) continue;

    if (options.cull_backfaces) {
      // Outward normal n = (b - a) x (c - a) in 3D; back-facing if n . a >= 0.
      const float* a = vertices_cam + 3 * idx[0];
      const float* b = vertices_cam + 3 * idx[1];
      const float* c = vertices_cam + 3 * idx[2];
      double e1[3] = {double(b[0]) - a[0], double(b[1]) - a[1], double(b[2]) - a[2]};
      double e2[3] = {double(c[0]) - a[0], double(c[1]) - a[1], double(c[2]) - a[2]};
      double n[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                     e1[0] * e2[1] - e1[1] * e2[0]};
      if (n[0] * a[0] + n[1] * a[1] + n[2] * a[2] >= 0) continue;
    }

    // Order the vertices so that the signed area (edge function of v2 against
    // edge v0→v1) is positive; `slot` maps the ordered vertices back to the
    // face's own vertex order for the barycentrics.
    int slot[3] = {0, 1, 2};
    int64_t area =
        (p[1]->x - p[0]->x) * (p[2]->y - p[0]->y) - (p[1]->y - p[0]->y) * (p[2]->x - p[0]->x);
    if (area == 0) continue;
    if (area < 0) {
      std::swap(p[1], p[2]);
      std::swap(slot[1], slot[2]);
      area = -area;
    }
    const int64_t x0 = p[0]->x, y0 = p[0]->y, x1 = p[1]->x, y1 = p[1]->y, x2 = p[2]->x,
                  y2 = p[2]->y;

    // Pixel range whose centres (kSub*col + kHalf) lie within the bounding box.
    const int64_t minx = std::min({x0, x1, x2}), maxx = std::max({x0, x1, x2});
    const int64_t miny = std::min({y0, y1, y2}), maxy = std::max({y0, y1, y2});
    int64_t c0 = std::max<int64_t>(0, -floor_div(-(minx - kHalf), kSub));
    int64_t c1 = std::min<int64_t>(W - 1, floor_div(maxx - kHalf, kSub));
    int64_t r0 = std::max<int64_t>(0, -floor_div(-(miny - kHalf), kSub));
    int64_t r1 = std::min<int64_t>(H - 1, floor_div(maxy - kHalf, kSub));
    if (c0 > c1 || r0 > r1) continue;

    // Edge functions E_ab(P) = (bx-ax)(Py-ay) - (by-ay)(Px-ax); E_12 weights
    // v0, E_20 weights v1, E_01 weights v2 (they sum to `area`).
    const int64_t bias0 = edge_bias(x1, y1, x2, y2);  // edge 1→2
    const int64_t bias1 = edge_bias(x2, y2, x0, y0);  // edge 2→0
    const int64_t bias2 = edge_bias(x0, y0, x1, y1);  // edge 0→1
    // Steps per pixel in x (column) and y (row).
    const int64_t e0dx = -(y2 - y1) * kSub, e0dy = (x2 - x1) * kSub;
    const int64_t e1dx = -(y0 - y2) * kSub, e1dy = (x0 - x2) * kSub;
    const int64_t e2dx = -(y1 - y0) * kSub, e2dy = (x1 - x0) * kSub;
    const int64_t px0 = c0 * kSub + kHalf, py0 = r0 * kSub + kHalf;
    int64_t e0row = (x2 - x1) * (py0 - y1) - (y2 - y1) * (px0 - x1);
    int64_t e1row = (x0 - x2) * (py0 - y2) - (y0 - y2) * (px0 - x2);
    int64_t e2row = (x1 - x0) * (py0 - y0) - (y1 - y0) * (px0 - x0);

    const double inv_area = 1.0 / double(area);
    const float iz[3] = {p[0]->inv_z, p[1]->inv_z, p[2]->inv_z};

    for (int64_t r = r0; r <= r1; ++r) {
      int64_t e0 = e0row, e1 = e1row, e2 = e2row;
      for (int64_t c = c0; c <= c1; ++c) {
        if (e0 + bias0 >= 0 && e1 + bias1 >= 0 && e2 + bias2 >= 0) {
          // Screen-space barycentrics, then perspective correction: 1/z is
          // affine in screen space, so z = 1 / sum(b_i / z_i).
          const double b0 = double(e0) * inv_area, b1 = double(e1) * inv_area,
                       b2 = double(e2) * inv_area;
          const double w0 = b0 * iz[0], w1 = b1 * iz[1], w2 = b2 * iz[2];
          const double s = w0 + w1 + w2;
          const float z = float(1.0 / s);
          const int64_t pix = r * W + c;
          if (z < depth[pix]) {
            depth[pix] = z;
            face_id[pix] = int32_t(f);
            if (bary) {
              float* bp = bary + 3 * pix;
              const double inv_s = 1.0 / s;
              bp[slot[0]] = float(w0 * inv_s);
              bp[slot[1]] = float(w1 * inv_s);
              bp[slot[2]] = float(w2 * inv_s);
            }
          }
        }
        e0 += e0dx;
        e1 += e1dx;
        e2 += e2dx;
      }
      e0row += e0dy;
      e1row += e1dy;
      e2row += e2dy;
    }
  }
}

void parallel_for(int64_t n, int num_threads, const std::function<void(int64_t)>& fn) {
  if (n <= 0) return;
  int nt = num_threads > 0 ? num_threads : int(std::max(1u, std::thread::hardware_concurrency()));
  nt = int(std::min<int64_t>(nt, n));
  if (nt == 1) {
    for (int64_t i = 0; i < n; ++i) fn(i);
    return;
  }
  std::exception_ptr first_error;
  std::mutex mu;
  std::vector<std::thread> threads;
  threads.reserve(nt);
  for (int t = 0; t < nt; ++t) {
    const int64_t begin = n * t / nt, end = n * (t + 1) / nt;
    threads.emplace_back([&, begin, end] {
      try {
        for (int64_t i = begin; i < end; ++i) fn(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (!first_error) first_error = std::current_exception();
      }
    });
  }
  for (auto& th : threads) th.join();
  if (first_error) std::rethrow_exception(first_error);
}

std::vector<Fragments> rasterize_batch(const std::vector<Camera>& cameras,
                                       const float* vertices_cam, int64_t batch,
                                       int64_t num_vertices, const int32_t* faces,
                                       int64_t num_faces, const RasterOptions& options,
                                       int num_threads) {
  MSHAPE_CHECK(cameras.size() == 1 || int64_t(cameras.size()) == batch,
               "render::rasterize_batch: cameras must have 1 or B=", batch, " entries, got ",
               cameras.size());
  std::vector<Fragments> out(batch);
  parallel_for(batch, num_threads, [&](int64_t b) {
    const Camera& cam = cameras.size() == 1 ? cameras[0] : cameras[b];
    rasterize(cam, vertices_cam + b * num_vertices * 3, num_vertices, faces, num_faces, options,
              out[b]);
  });
  return out;
}

}  // namespace mshape::render
