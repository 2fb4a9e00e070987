#pragma once
// Readers of a proxy's joint heatmaps for tests (header-only; link mshape::encoding):
//   heatmap_peak(p, k, &u, &v, &value)  peak of heatmap k, continuous frame (pixel centre +0.5)
//   heatmap_sum(p, k)                   total heat of heatmap k
// Heatmap k is channel 1 + k of p.data ([C,R,R] float32; channel 0 is the silhouette).

#include <cstddef>

#include "encoding/proxy.h"

namespace mshape::test {

inline void heatmap_peak(const encoding::Proxy& p, int k, double* u, double* v, float* value) {
  const int R = p.resolution;
  const float* hm = p.data.data() + size_t(1 + k) * R * R;
  int best = 0;
  for (int i = 1; i < R * R; ++i)
    if (hm[i] > hm[best]) best = i;
  *u = best % R + 0.5;
  *v = best / R + 0.5;
  *value = hm[best];
}

inline float heatmap_sum(const encoding::Proxy& p, int k) {
  const int R = p.resolution;
  const float* hm = p.data.data() + size_t(1 + k) * R * R;
  double s = 0;
  for (int i = 0; i < R * R; ++i) s += hm[i];
  return float(s);
}

}  // namespace mshape::test
