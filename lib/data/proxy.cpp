#include "data/proxy.h"

#include "core/error.h"
#include "data/pw3d.h"
#include "data/ssp3d.h"
#include "io/image.h"

namespace mshape::data {

encoding::CropTransform ssp3d_crop(const Ssp3dDataset& d, int64_t i, int resolution,
                                   double bbox_scale) {
  MSHAPE_CHECK(i >= 0 && i < d.size(), "ssp3d_crop: row ", i, " out of range [0,", d.size(), ")");
  const float* c = d.bbox_centres.data_ptr<float>() + 2 * i;
  const double side = double(d.bbox_whs.data_ptr<float>()[i]) * bbox_scale;
  // Stored as (row, col) = (y, x).
  return encoding::square_crop(c[1], c[0], side, resolution);
}

encoding::Proxy ssp3d_proxy(const Ssp3dDataset& d, int64_t i,
                            const encoding::ProxyEncoding& encoding,
                            const encoding::ProxyInputOptions& input) {
  const encoding::CropTransform crop = ssp3d_crop(d, i, encoding.resolution, input.bbox_scale);
  const cv::Mat sil = io::load_image_rgb(d.silhouette_path(i));
  return encoding::make_proxy(sil, d.joints2d.data_ptr<float>() + i * kNumCoco * 3, crop, encoding,
                              input);
}

encoding::CropTransform pw3d_crop(const Pw3dDataset& d, int64_t i, int resolution) {
  MSHAPE_CHECK(i >= 0 && i < d.size(), "pw3d_crop: row ", i, " out of range [0,", d.size(), ")");
  const float* c = d.center.data_ptr<float>() + 2 * i;
  return encoding::square_crop(c[0], c[1], d.box_size.data_ptr<float>()[i], resolution);
}

}  // namespace mshape::data
