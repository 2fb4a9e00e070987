#pragma once
// Proxy representations from a dataset's own silhouettes and 2D joints (the
// "GT silhouette + 2D joint heatmaps" inputs of the paper's supplementary
// Table 6): the dataset's stored person box as a square crop, then
// encoding::make_proxy (encoding/proxy.h), the same encoding and drawing as
// the training proxies, so evaluation and training inputs agree to the bit.
//
// Coordinates: the continuous pixel frame of render/camera.h (pixel (col,row)
// covers [col,col+1) x [row,row+1), centre at +0.5), for the source image and
// for the crop (encoding/framing.h square_crop).

#include <cstdint>

#include "encoding/proxy.h"

namespace mshape::data {

struct Ssp3dDataset;
struct Pw3dDataset;

// SSP-3D row i: crop centred at bbox_centres[i] (stored (row, col)) with side
// bbox_whs[i] * bbox_scale, onto resolution x resolution.
encoding::CropTransform ssp3d_crop(const Ssp3dDataset& d, int64_t i, int resolution,
                                   double bbox_scale);
// Loads silhouettes/<fname> and builds the proxy of row i from it and
// joints2D[i] (crop by input.bbox_scale).
encoding::Proxy ssp3d_proxy(const Ssp3dDataset& d, int64_t i,
                            const encoding::ProxyEncoding& encoding,
                            const encoding::ProxyInputOptions& input);

// 3DPW row i: crop centred at center[i] (x, y) with side box_size[i] (SPIN's
// 1.2 margin is already in its scale, so bbox_scale is not applied).
encoding::CropTransform pw3d_crop(const Pw3dDataset& d, int64_t i, int resolution);

}  // namespace mshape::data
