#include "encoding/framing.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace mshape::encoding {

CropTransform square_crop(double centre_x, double centre_y, double side, int resolution) {
  MSHAPE_CHECK(side > 0 && std::isfinite(side), "square_crop: side must be > 0, got ", side);
  MSHAPE_CHECK(resolution > 0, "square_crop: resolution must be > 0, got ", resolution);
  CropTransform t;
  t.resolution = resolution;
  t.scale = resolution / side;
  t.offset_x = 0.5 * resolution - t.scale * centre_x;
  t.offset_y = 0.5 * resolution - t.scale * centre_y;
  return t;
}

bool person_box(const uint8_t* mask, int width, int height, size_t row_stride, const float* kp,
                double min_score, PersonBox* box) {
  int x0 = width, y0 = height, x1 = -1, y1 = -1;
  if (mask) {
    for (int y = 0; y < height; ++y) {
      const uint8_t* row = mask + size_t(y) * row_stride;
      for (int x = 0; x < width; ++x)
        if (row[x]) {
          x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
        }
    }
  }
  // Pixel boxes in the continuous frame: the last pixel ends at x1 + 1.
  double bx0 = 1e300, by0 = 1e300, bx1 = -1e300, by1 = -1e300;
  if (x1 >= 0) bx0 = x0, by0 = y0, bx1 = x1 + 1.0, by1 = y1 + 1.0;
  bool any = x1 >= 0;
  if (kp) {
    for (int j = 0; j < 17; ++j) {
      const float x = kp[3 * j], y = kp[3 * j + 1], s = kp[3 * j + 2];
      if (!(std::isfinite(x) && std::isfinite(y) && s >= min_score && x >= 0 && y >= 0 &&
            x < width && y < height))
        continue;
      bx0 = std::min<double>(bx0, x), bx1 = std::max<double>(bx1, x);
      by0 = std::min<double>(by0, y), by1 = std::max<double>(by1, y);
      any = true;
    }
  }
  if (!any) return false;
  box->x0 = bx0, box->y0 = by0, box->x1 = bx1, box->y1 = by1;
  return true;
}

CropTransform person_crop(const PersonBox& b, double bbox_scale, int resolution,
                          double scale_jitter, double shift_x, double shift_y) {
  const double side = std::max(b.x1 - b.x0, b.y1 - b.y0) * (bbox_scale + scale_jitter);
  MSHAPE_CHECK(side > 0 && std::isfinite(side), "person_crop: the crop side must be > 0, got ",
               side, " (box ", b.x1 - b.x0, " x ", b.y1 - b.y0, ", scale ",
               bbox_scale + scale_jitter, ")");
  // Shifting the crop's centre by +shift crop pixels = by shift / scale source pixels.
  const double per_px = side / resolution;
  return square_crop(0.5 * (b.x0 + b.x1) + shift_x * per_px, 0.5 * (b.y0 + b.y1) + shift_y * per_px,
                     side, resolution);
}

}  // namespace mshape::encoding
