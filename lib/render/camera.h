#pragma once
// Pinhole camera and the body→camera frame convention shared by the renderer,
// the synthetic-data generator and every picture the project draws.
//
// Camera frame (OpenCV convention): x right, y down, z forward (into the scene),
// metres. A point p_cam = (X, Y, Z) with Z > 0 projects to pixel coordinates
//   u = fx * X / Z + cx,   v = fy * Y / Z + cy
// in the continuous image frame in which pixel (col, row) covers
// [col, col + 1) x [row, row + 1) and has its centre at (col + 0.5, row + 0.5).
// So cx = W / 2, cy = H / 2 is the image centre, and normalised coordinates
// 2u / W - 1 span [-1, 1] over the image (the network's 2D target convention).
//
// Body frame (SMPL): y up, the body facing +z, its own left at +x, metres.
// It is put in front of the camera by
//   p_cam = R_cam_from_body * p_body + t_cam,   R_cam_from_body = diag(1, -1, -1),
// a 180° rotation about x (as STRAPS does). With it, the body's head is up in
// the image, a body with zero global orientation faces the camera, and the
// body's left appears on the image's right. t_cam is the body's translation in
// the camera frame (the paper samples it with mean (0, -0.2, 2.5) m, i.e. the
// pelvis 2.5 m in front of the camera and 0.2 m above the optical axis).

#include <cstdint>

namespace mshape::render {

struct Camera {
  double fx = 300.0;  // focal length, pixels
  double fy = 300.0;  // focal length, pixels
  double cx = 128.0;  // principal point, pixels (continuous frame above)
  double cy = 128.0;
  int width = 256;  // image size, pixels
  int height = 256;

  // Square pixels, principal point at the image centre.
  static Camera centred(double focal, int width, int height) {
    Camera c;
    c.fx = c.fy = focal;
    c.cx = 0.5 * width;
    c.cy = 0.5 * height;
    c.width = width;
    c.height = height;
    return c;
  }

  // Projects a camera-frame point (Z > 0) to pixel coordinates.
  void project(double X, double Y, double Z, double* u, double* v) const {
    *u = fx * X / Z + cx;
    *v = fy * Y / Z + cy;
  }

  // Throws mshape::Error if the size is not positive or a focal length is not.
  void check() const;
};

// p_cam = diag(1,-1,-1) * p_body + t_cam for n points, [n,3] float32 in and out
// (in and out may alias). t_cam: [3], metres, camera frame.
void cam_from_body(const float* points_body, int64_t n, const double t_cam[3], float* points_cam);

}  // namespace mshape::render
