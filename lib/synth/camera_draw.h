#pragma once
// The per-sample camera of the synthetic generator (generator.h, steps 3-4),
// shared by the training generator and the on-disk synthetic evaluation set
// (pipeline/synthetic_set.h) so that both draw the same cameras and crops.

#include <array>
#include <cstdint>

#include "core/random.h"
#include "encoding/framing.h"
#include "render/camera.h"
#include "synth/generator.h"

namespace mshape::synth {

struct CameraDraw {
  double t[3] = {0, 0, 0};                      // camera translation, metres (t_z >= min_depth)
  int mode = 0;                                 // 0 none, 1 crop, 2 extreme crop
  double zoom_c = 1, shift_x = 0, shift_y = 0;  // crop
  double zoom_e = 1, jit_x = 0, jit_y = 0;      // extreme crop
  int joint_e = 0;                              // COCO joint the extreme crop zooms on
};

// Draws translation, crop mode and every crop parameter, in a fixed order
// whatever the mode (so later draws of the stream do not depend on it).
CameraDraw draw_camera(const CameraSamplingOptions& co, const CropOptions& cr, Rng& rng);

// The R x R pinhole camera of `d` (focal length scaled by R / 256); for the
// extreme crop, `joints_cam` [17*3] (camera frame, metres) locates joint_e.
render::Camera crop_camera(const CameraDraw& d, const CameraSamplingOptions& co, int R,
                           const float* joints_cam);
// The same crops on top of a given R x R camera `framed` (synth.framing: the
// person-box framing): the zoom and shift act about the image centre
// (u'' = zoom (u' - R/2) + R/2 + shift R), the extreme crop multiplies the
// framed focal length and recentres on joint_e as above.
render::Camera crop_camera(const CameraDraw& d, const render::Camera& framed,
                           const float* joints_cam);

// synth.framing's jitter (generator.h step 4): scale U(±scale_jitter), then
// centre x and y U(±centre_jitter) in crop pixels at R (centre_jitter is given
// at 256²). Draws nothing and returns zeros when framing is off, so streams
// made without it are unchanged.
std::array<double, 3> draw_framing_jitter(const FramingOptions& fr, int R, Rng& rng);

// synth.framing's person-box camera (generator.h step 4), the front end's
// framing rule on a render: the base R x R camera of `co` (focal length scaled
// by R / 256) is grown into a canvas that holds the whole mesh, the mesh
// `verts_cam` [V*3] (camera frame, metres; faces [F*3]) is rasterised on it,
// and encoding::person_box of its silhouette and the in-image COCO joints
// `joints_cam` [17*3] (camera frame, metres) gives the box; its crop is
// encoding::person_crop(box, bbox_scale, R, jitter[0] (scale), jitter[1],
// jitter[2] (centre, crop px)). On success `*framed` is the R x R camera that
// sees that crop and `*framing` the crop itself; returns false (outputs
// untouched) when nothing of the body is in front of the camera. Apply the
// paper's crops after it with crop_camera(d, *framed, joints_cam). Used by the
// generator and the synthetic evaluation set (pipeline/synthetic_set.h), so
// both frame alike. Thread-safe (per-thread scratch).
bool person_box_camera(const CameraSamplingOptions& co, int R, double bbox_scale,
                       const float* verts_cam, int64_t V, const int32_t* faces, int64_t F,
                       const float* joints_cam, const double jitter[3], render::Camera* framed,
                       encoding::CropTransform* framing);

}  // namespace mshape::synth
