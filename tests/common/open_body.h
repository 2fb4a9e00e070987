#pragma once
// Test fixtures on the open body model (header-only; link mshape::body, and
// mshape::demo for exact_proxy):
//   open_body_model()   the 10-β open body model, built once per process
//                       through the real file format (save + load)
//   exact_proxy(...)    the exact evidence of a body through a
//                       weak-perspective camera, in the demo's fit convention

#include "core/torch_api.h"

#include <unistd.h>

#include <string>

#include "body/body_model.h"
#include "body/model_data.h"
#include "bodybuild/open_model.h"
#include "common/test_support.h"
#include "encoding/proxy.h"
#include "demo/figures.h"

namespace mshape::test {

inline body::BodyModel& open_body_model() {
  static body::BodyModel model = [] {
    TempDir dir("mshape_test_open_body");
    const auto path = (dir.path / "open.npz").string();
    body::save_open_body_model(path, body::build_open_body_model());
    return body::BodyModel(body::load_body_model(path, 10), body::BodyModelOptions());
  }();
  return model;
}

// A proxy whose silhouette is the mesh's coverage through `cam` (s, tx, ty)
// and whose joints are the COCO joints through the overlay's view (all kept,
// confidence 0.9): what demo::fit_measure scores 0 and IoU 1.
// b: a body output of batch 1 with coco_joints; faces: [F,3] int32.
inline encoding::Proxy exact_proxy(const body::BodyOutput& b, const float cam[3], int R,
                               const at::Tensor& faces) {
  encoding::CropTransform id;
  id.resolution = R;
  const auto view = demo::weak_perspective_view(cam, id, 1.0, R, R);
  const auto v = b.vertices[0].contiguous();
  const auto vc = demo::camera_from_body(v.data_ptr<float>(), v.size(0));
  const auto f = faces.contiguous();
  const cv::Mat cover =
      demo::render_coverage(view, vc.data(), v.size(0), f.data_ptr<int32_t>(), f.size(0));
  encoding::Proxy p;
  p.resolution = R;
  p.data.assign(size_t(18) * R * R, 0.f);
  for (int i = 0; i < R * R; ++i) p.data[size_t(i)] = cover.data[i] ? 1.f : 0.f;
  const auto j = b.coco_joints[0].contiguous();
  const auto jc = demo::camera_from_body(j.data_ptr<float>(), 17);
  for (int k = 0; k < 17; ++k) {
    p.joints[size_t(2 * k)] = float(view.k * jc[size_t(3 * k)] + view.u0);
    p.joints[size_t(2 * k + 1)] = float(view.k * jc[size_t(3 * k + 1)] + view.v0);
    p.visible[size_t(k)] = 1;
    p.confidence[size_t(k)] = 0.9f;
  }
  p.crop.resolution = R;
  return p;
}

}  // namespace mshape::test
