#pragma once
// The crop transform and the person's square crop: ONE rule for inference
// and training framing.
//
// Inference (proxy/front_end.cpp build_proxy, step 5) frames a photo by the
// square box around the selected person's mask and confident keypoints, times
// bbox_scale (1.2, STRAPS / the successor), resized to the network resolution.
// With synth.framing enabled the training generator frames every rendered
// proxy by the same rule (issue #14 point 4), so the network sees at training
// time the framing it gets at test time. Datasets crop their stored boxes
// with square_crop (data/proxy.h).
//
// Coordinates: the continuous pixel frame of render/camera.h (pixel (col,row)
// covers [col,col+1) x [row,row+1), centre at +0.5), in the source image and
// in the crop. Torch- and OpenCV-free.

#include <cstddef>
#include <cstdint>

namespace mshape::encoding {

// Axis-aligned scale + shift from source pixels to crop pixels.
struct CropTransform {
  double scale = 1.0;     // crop pixels per source pixel
  double offset_x = 0.0;  // u' = scale * u + offset_x
  double offset_y = 0.0;  // v' = scale * v + offset_y
  int resolution = 0;     // crop is resolution x resolution

  void apply(double u, double v, double* u_out, double* v_out) const {
    *u_out = scale * u + offset_x;
    *v_out = scale * v + offset_y;
  }
  void invert(double u_crop, double v_crop, double* u, double* v) const {
    *u = (u_crop - offset_x) / scale;
    *v = (v_crop - offset_y) / scale;
  }
};

// The square box of side `side` (> 0) centred at (centre_x, centre_y), source
// pixels, onto resolution x resolution: u' = (u - cx) * R / side + R / 2.
CropTransform square_crop(double centre_x, double centre_y, double side, int resolution);

// The person's box, source pixels (continuous frame): x in [x0, x1), y in [y0, y1).
struct PersonBox {
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

// Box of the mask's person pixels (mask[y * row_stride + x] != 0; pixel
// (x, y) spans [x, x+1) x [y, y+1)) united with the positions of the
// keypoints17x3 ((x, y, score), COCO-17, source pixels; may be null) whose
// score >= min_score and which lie inside the image (finite, 0 <= x < width,
// 0 <= y < height: the front end's "confident" test). False (box untouched)
// when neither gives a point.
bool person_box(const uint8_t* mask, int width, int height, size_t row_stride,
                const float* keypoints17x3, double min_score, PersonBox* box);

// The crop of a person box: a square of side max(w, h) * (bbox_scale +
// scale_jitter) centred on the box, shifted by (shift_x, shift_y) crop pixels
// (the centre jitter; the person moves by -shift in the crop), onto
// resolution x resolution. With zero jitter this is exactly the front end's
// crop. Throws if the side is not > 0.
CropTransform person_crop(const PersonBox& box, double bbox_scale, int resolution,
                          double scale_jitter = 0.0, double shift_x = 0.0, double shift_y = 0.0);

}  // namespace mshape::encoding
