#include <catch2/catch.hpp>

#include <cmath>

#include "core/torch_api.h"

#include "testing/fixtures.h"
#include "data/proxy.h"
#include "data/ssp3d.h"

#include "common/proxy_heatmaps.h"
#include "test_util.h"

using namespace mshape;
using namespace mshape::data;

TEST_CASE("proxy: from the SSP-3D fixture's own silhouettes and joints", "[data][proxy]") {
  test::TempDir dir;
  Ssp3dFixtureOptions fo;
  fo.images_per_subject = {2, 2};
  fo.seed = 3;
  fo.low_confidence_prob = 0.3;
  fo.write_images = false;
  write_ssp3d_fixture(dir.sub("ssp3d"), test::test_model(), fo);
  Ssp3dOptions so;
  so.root = dir.sub("ssp3d");
  const Ssp3dDataset d = load_ssp3d(so);
  const encoding::ProxyEncoding enc;
  const encoding::ProxyInputOptions in;
  int dropped = 0, drawn = 0;
  for (int64_t i = 0; i < d.size(); ++i) {
    const encoding::Proxy p = ssp3d_proxy(d, i, enc, in);
    const float* j = d.joints2d.data_ptr<float>() + i * 17 * 3;
    const float row = d.bbox_centres[i][0].item<float>(), col = d.bbox_centres[i][1].item<float>();
    const double side = d.bbox_whs[i].item<float>() * 1.2;
    // The silhouette's tight box fills 1/1.2 of the crop along its long side.
    double sil_sum = 0;
    for (int k = 0; k < 256 * 256; ++k) sil_sum += p.data[size_t(k)];
    CHECK(sil_sum > 1000);
    for (int k = 0; k < 17; ++k) {
      const double eu = (j[3 * k] - col) * 256.0 / side + 128.0;
      const double ev = (j[3 * k + 1] - row) * 256.0 / side + 128.0;
      if (j[3 * k + 2] < 0.025f) {
        CHECK(p.visible[size_t(k)] == 0);
        CHECK(test::heatmap_sum(p, k) == 0.f);
        ++dropped;
        continue;
      }
      REQUIRE(p.visible[size_t(k)] == 1);
      ++drawn;
      double u, v;
      float val;
      test::heatmap_peak(p, k, &u, &v, &val);
      CHECK(std::abs(u - eu) <= 1.0);
      CHECK(std::abs(v - ev) <= 1.0);
    }
  }
  CHECK(dropped > 0);
  CHECK(drawn > 0);
}

