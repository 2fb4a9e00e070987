#pragma once
// CPU triangle rasteriser with a z-buffer (torch-free).
//
// Geometry: vertices in the camera frame of render/camera.h (x right, y down,
// z forward, metres) as [V,3] float32; faces as [F,3] int32 vertex indices.
// Each pixel is sampled once, at its centre. Projected vertices are snapped to
// 1/256 pixel and the edge functions are evaluated exactly in 64-bit integers,
// with the top-left fill rule: a pixel centre exactly on an edge belongs to the
// triangle for which that edge is a top edge (horizontal, interior below it) or
// a left edge. Triangles sharing an edge therefore never both cover, and never
// both miss, a pixel centre on it (no gaps, no double pixels).
//
// Depth test: nearer camera z wins; an exact tie keeps the lower face index, so
// the result does not depend on anything but the inputs.
// Limits (documented, not errors): a triangle with a vertex at z < near is
// dropped (no near-plane clipping; bodies in front of the camera never need
// it), as is one with a vertex projecting beyond ±2^20 pixels, and degenerate
// (zero-area) ones.

#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "core/options.h"
#include "render/camera.h"

namespace mshape::render {

struct RasterOptions {
  double near = 0.01;              // metres; triangles with a vertex nearer are dropped
  bool cull_backfaces = false;     // drop triangles whose outward normal faces away
  bool store_barycentrics = true;  // fill Fragments::bary (needed for shading, colours)

  void visit(mshape::OptionsVisitor& v) {
    v.field("near", near);
    v.field("cull_backfaces", cull_backfaces);
    v.field("store_barycentrics", store_barycentrics);
  }
  void check() const;
};

// Per-pixel result of rasterisation, row-major [H,W] (pixel index row*W+col).
struct Fragments {
  int width = 0;
  int height = 0;
  std::vector<int32_t> face_id;  // [H*W], -1 = background
  std::vector<float> depth;      // [H*W], camera z in metres, +inf = background
  // [H*W*3] perspective-correct barycentric weights of the face's three vertices
  // (sum 1); zero on background. Empty unless RasterOptions::store_barycentrics.
  std::vector<float> bary;

  int64_t num_pixels() const { return int64_t(width) * height; }
  // Number of covered pixels.
  int64_t coverage() const;
};

// Front-facing convention: a face (a, b, c) faces outward along
// (p_b - p_a) x (p_c - p_a) (counter-clockwise seen from outside, as SMPL's
// faces are); cull_backfaces drops faces whose outward normal points away from
// the camera. `out` is resized and overwritten (reusing its storage).
void rasterize(const Camera& camera, const float* vertices_cam, int64_t num_vertices,
               const int32_t* faces, int64_t num_faces, const RasterOptions& options,
               Fragments& out);

// Rasterises B meshes that share one face list: vertices_cam [B,V,3] float32,
// cameras [B] (or one camera for all if cameras.size() == 1). Images are
// independent, so they are spread over `num_threads` std::threads (<= 0: all
// hardware threads); results do not depend on the thread count.
std::vector<Fragments> rasterize_batch(const std::vector<Camera>& cameras,
                                       const float* vertices_cam, int64_t batch,
                                       int64_t num_vertices, const int32_t* faces,
                                       int64_t num_faces, const RasterOptions& options,
                                       int num_threads = 0);

// Runs fn(i) for i in [0, n) on up to num_threads threads (<= 0: all hardware
// threads), each thread taking a contiguous block. Rethrows the first exception.
void parallel_for(int64_t n, int num_threads, const std::function<void(int64_t)>& fn);

}  // namespace mshape::render
