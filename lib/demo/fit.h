#pragma once
// How well a prediction fits its own proxy: the numbers a user reads to decide
// whether to trust a result (issue #14, point 7). Both are computed in the
// crop frame of the proxy (R x R pixels, render/camera.h's continuous pixel
// frame), with the network's weak-perspective camera cam = (s, tx, ty):
// camera-frame points p = diag(1, -1, -1)·p_body project to normalised crop
// coordinates n = s·(p_xy + t) (geometry::weak_perspective_project, as the
// training's 2D loss does) and crop pixels (n + 1)·R/2 (the overlay's view,
// demo/figures.h).
//
//   joint_distance  mean Euclidean distance of the predicted COCO-17 joints
//                   from the proxy's kept joints (Proxy::visible: those above
//                   the joint threshold and in frame), as a fraction of the
//                   crop side R; NaN when no joint was kept (joint_count 0)
//   silhouette_iou  intersection over union of the mesh's coverage (the
//                   rasteriser's pixel-centre coverage, render_coverage) with
//                   the proxy's silhouette channel > 0.5; NaN if both are empty

#include <cstdint>
#include <limits>
#include <vector>

#include <ATen/core/Tensor.h>

#include "encoding/proxy.h"

namespace mshape::demo {

struct FitMeasure {
  double joint_distance = std::numeric_limits<double>::quiet_NaN();  // fraction of the crop
                                                                     // side (NaN: no kept joint)
  int joint_count = 0;  // kept joints the distance is averaged over
  double silhouette_iou = std::numeric_limits<double>::quiet_NaN();  // [0, 1] (NaN: both empty)
};

// coco_joints_body: [17,3] float32, metres, body frame (body::BodyOutput::coco_joints
//   of the mean-parameter mesh); undefined is allowed (then joint_count 0, distance NaN).
// vertices_body: [V,3] float32, metres, body frame (the same mesh).
// faces: [F,3] int32 vertex indices.
// cam: [3] float32 (s, tx, ty), the network's camera for this proxy; s > 0.
// proxy: the network's input (resolution R, silhouette channel, joints in crop pixels).
// All CPU tensors. Throws (TORCH_CHECK) on a wrong shape, dtype or device.
FitMeasure fit_measure(const at::Tensor& coco_joints_body, const at::Tensor& vertices_body,
                       const at::Tensor& faces, const at::Tensor& cam, const encoding::Proxy& proxy);

// The group's figures: the mean of the images' joint distances and IoUs
// (NaNs left out; NaN if there is none) and the total joint count.
FitMeasure mean_fit(const std::vector<FitMeasure>& fits);

}  // namespace mshape::demo
