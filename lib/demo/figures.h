#pragma once
// Pictures of the demo (paper Figure 2): meshes rendered with an
// orthographic camera (the network's weak-perspective camera is one), the
// proxy representation, per-vertex colour maps with a colour bar.
//
// Frames: "camera frame" points are x right, y down, z forward (render/camera.h);
// body-frame points (SMPL: y up, facing +z) go to it by diag(1, -1, -1).
// Images are cv::Mat CV_8UC3 in RGB order (io/image.h convention).

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "encoding/proxy.h"
#include "render/shading.h"

namespace mshape::demo {

// Orthographic pixel mapping of camera-frame points: u = k·x + u0, v = k·y + v0
// (continuous pixel frame of render/camera.h), image width x height.
struct OrthoView {
  double k = 1, u0 = 0, v0 = 0;
  int width = 0, height = 0;
};

// The photo view of the network's weak-perspective camera cam = (s, tx, ty):
// crop-normalised coordinates n = s·(xy + t) in [-1, 1] (geometry/projection.h),
// crop pixels (n + 1)·R/2, photo pixels through crop.invert(), then scaled by
// `photo_scale` (output pixels per photo pixel) into a width x height picture.
OrthoView weak_perspective_view(const float cam[3], const encoding::CropTransform& crop,
                                double photo_scale, int width, int height);

// A view that fits the points' x-y bounding box into width x height with
// `margin` (fraction of the size) on every side, centred.
OrthoView fit_view(const float* points_cam, int64_t num_points, int width, int height,
                   double margin = 0.06);

// Body frame [V,3] -> camera frame [V,3]: diag(1, -1, -1), nothing else (the
// frame the network's camera projects from).
std::vector<float> camera_from_body(const float* vertices_body, int64_t num_vertices);

// Body frame [V,3] -> camera frame [V,3] after a rotation by `yaw_deg` about the
// body's vertical axis through the centre of its bounding box (0 = front view,
// 90 = the body's left side faces the camera).
std::vector<float> body_to_camera(const float* vertices_body, int64_t num_vertices,
                                  double yaw_deg = 0);

struct MeshStyle {
  render::ShadeOptions shade;         // colour, light, background colour
  const float* vertex_rgb = nullptr;  // [V,3] in [0,1] replaces shade.colour if given
  float opacity = 1.f;                // mesh over the background: 1 = opaque
};

// Renders the mesh (camera frame, faces [F,3] int32) through `view`. The
// background is `background` (CV_8UC3 RGB of the view's size) if non-empty,
// else shade.background. Exact orthographic projection (the rasteriser's
// pinhole camera is given points pre-scaled by their depth).
cv::Mat render_mesh(const OrthoView& view, const float* vertices_cam, int64_t num_vertices,
                    const int32_t* faces, int64_t num_faces, const MeshStyle& style,
                    const cv::Mat& background = cv::Mat());

// The pixels the mesh covers through `view` (the same rasterisation as
// render_mesh: one sample at each pixel centre), CV_8UC1 of the view's size,
// 255 = covered, 0 = background.
cv::Mat render_coverage(const OrthoView& view, const float* vertices_cam, int64_t num_vertices,
                        const int32_t* faces, int64_t num_faces);

// Per-vertex colours [V,3] from values through render::colormap, t = value / vmax.
std::vector<float> colour_map(const std::vector<float>& values, double vmax);

// A "nice" upper bound (1, 2, 2.5, 5 x 10^k) >= the largest value (>= 1e-6).
double nice_ceiling(double x);

// The picture with a vertical colour bar appended on the right: the colour
// map from 0 (bottom) to vmax (top), 5 labelled ticks, `units` under it.
cv::Mat with_colour_bar(const cv::Mat& image, double vmax, const std::string& units);

// Proxy picture: silhouette grey, heatmaps coloured (the person's left joints
// cyan/blue, right orange/red, face green), joint centres of drawn heatmaps as
// dots; upscaled (nearest) to at least `min_size` pixels.
cv::Mat proxy_picture(const encoding::Proxy& proxy, int min_size = 256);

// Text over a picture (top-left, white on a dark box); returns a copy.
cv::Mat with_caption(const cv::Mat& image, const std::string& text);

// Side-by-side (equal heights are padded with `pad_rgb`), `gap` pixels apart.
cv::Mat hconcat(const std::vector<cv::Mat>& images, int gap = 6,
                cv::Scalar pad_rgb = cv::Scalar(255, 255, 255));

}  // namespace mshape::demo
