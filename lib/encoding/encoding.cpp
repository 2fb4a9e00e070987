#include "encoding/encoding.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include "core/error.h"

namespace mshape::encoding {

void ProxyEncoding::check() const {
  // 16..4096: the floor the generator and the model file always had (the
  // datasets' proxy builder allowed 8, which nothing used).
  MSHAPE_CHECK(resolution >= 16 && resolution <= 4096, "resolution: must be in [16,4096], got ",
               resolution);
  MSHAPE_CHECK(heatmap_sigma > 0, "heatmap_sigma: must be > 0, got ", heatmap_sigma);
  MSHAPE_CHECK(heatmap_truncate > 0, "heatmap_truncate: must be > 0, got ", heatmap_truncate);
  MSHAPE_CHECK(supersample >= 1 && supersample <= 8, "supersample: must be in [1,8], got ",
               supersample);
}

void ProxyInputOptions::check() const {
  MSHAPE_CHECK(bbox_scale > 0, "bbox_scale: must be > 0, got ", bbox_scale);
  MSHAPE_CHECK(joint_threshold >= 0 && joint_threshold <= 1,
               "joint_threshold: must be in [0,1], got ", joint_threshold);
}

void draw_proxy(const ProxyPlanes& s, double sigma, double truncate, float* out) {
  MSHAPE_CHECK(sigma > 0, "draw_proxy: heatmap sigma must be > 0, got ", sigma);
  MSHAPE_CHECK(s.width > 0 && s.height > 0 && s.silhouette && s.joints && s.visible,
               "draw_proxy: empty planes");
  const int W = s.width, H = s.height;
  const size_t plane = size_t(W) * H;
  if (s.coverage) {
    std::copy(s.coverage, s.coverage + plane, out);
  } else {
    for (size_t i = 0; i < plane; ++i) out[i] = float(s.silhouette[i]);
  }
  std::memset(out + plane, 0, plane * kNumJoints * sizeof(float));
  const double inv2s2 = 1.0 / (2.0 * sigma * sigma);
  const double reach = truncate * sigma;
  std::vector<float> gx(W), gy(H);
  for (int k = 0; k < kNumJoints; ++k) {
    if (!s.visible[k]) continue;
    const double u = s.joints[2 * k], v = s.joints[2 * k + 1];
    // Separable Gaussian over the window of pixel centres within `reach`.
    const int c0 = std::max(0, int(std::ceil(u - reach - 0.5)));
    const int c1 = std::min(W - 1, int(std::floor(u + reach - 0.5)));
    const int r0 = std::max(0, int(std::ceil(v - reach - 0.5)));
    const int r1 = std::min(H - 1, int(std::floor(v + reach - 0.5)));
    if (c0 > c1 || r0 > r1) continue;
    for (int c = c0; c <= c1; ++c) {
      const double d = c + 0.5 - u;
      gx[c] = float(std::exp(-d * d * inv2s2));
    }
    for (int r = r0; r <= r1; ++r) {
      const double d = r + 0.5 - v;
      gy[r] = float(std::exp(-d * d * inv2s2));
    }
    float* hm = out + plane * (1 + k);
    for (int r = r0; r <= r1; ++r) {
      float* row = hm + size_t(r) * W;
      const float y = gy[r];
      for (int c = c0; c <= c1; ++c) row[c] = y * gx[c];
    }
  }
}

}  // namespace mshape::encoding
