#include "render/image_io.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace mshape::render {

std::array<float, 3> colormap(float t) {
  // Piecewise-linear through viridis control points (matplotlib's values at
  // 0, 0.25, 0.5, 0.75, 1).
  static const float kStops[5][3] = {{0.267f, 0.005f, 0.329f},
                                     {0.229f, 0.322f, 0.546f},
                                     {0.128f, 0.567f, 0.551f},
                                     {0.369f, 0.789f, 0.383f},
                                     {0.993f, 0.906f, 0.144f}};
  if (!(t > 0.f)) t = 0.f;  // also maps NaN to 0
  if (t > 1.f) t = 1.f;
  const float x = t * 4.f;
  const int i = std::min(3, int(x));
  const float a = x - float(i);
  return {kStops[i][0] * (1 - a) + kStops[i + 1][0] * a,
          kStops[i][1] * (1 - a) + kStops[i + 1][1] * a,
          kStops[i][2] * (1 - a) + kStops[i + 1][2] * a};
}

std::vector<uint8_t> tile_grid(const std::vector<std::vector<uint8_t>>& tiles, int w, int h,
                               int cols, int gap, std::array<uint8_t, 3> gap_rgb, int* out_w,
                               int* out_h) {
  MSHAPE_CHECK(!tiles.empty() && w > 0 && h > 0 && cols > 0 && gap >= 0,
               "render::tile_grid: bad arguments");
  const int n = int(tiles.size());
  cols = std::min(cols, n);
  const int rows = (n + cols - 1) / cols;
  const int W = cols * w + (cols + 1) * gap, H = rows * h + (rows + 1) * gap;
  std::vector<uint8_t> out(size_t(W) * H * 3);
  for (size_t i = 0; i < out.size(); i += 3) {
    out[i] = gap_rgb[0];
    out[i + 1] = gap_rgb[1];
    out[i + 2] = gap_rgb[2];
  }
  for (int t = 0; t < n; ++t) {
    MSHAPE_CHECK(tiles[t].size() == size_t(w) * h * 3, "render::tile_grid: tile ", t,
                 " has the wrong size");
    const int ox = gap + (t % cols) * (w + gap), oy = gap + (t / cols) * (h + gap);
    for (int r = 0; r < h; ++r)
      std::copy(tiles[t].data() + size_t(r) * w * 3, tiles[t].data() + size_t(r + 1) * w * 3,
                out.data() + (size_t(oy + r) * W + ox) * 3);
  }
  *out_w = W;
  *out_h = H;
  return out;
}

}  // namespace mshape::render
