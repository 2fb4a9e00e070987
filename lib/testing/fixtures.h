#pragma once
// Tiny datasets in the REAL on-disk layouts of SSP-3D and 3DPW (SPIN npz),
// rendered from a body model, for tests and for running the evaluation path
// end to end without the real data. Everything is a pure function of the
// arguments (seeded; the same bytes on every run).
//
// Bodies: β ~ N(0, beta_std² I) per subject, poses from synth::PoseSampler
// (standing / walking families), global orientation = R_x(π) · R_body as the
// datasets store it (camera frame, so p_cam = p_posed + cam_trans). Pictures:
// render/rasterizer.h silhouettes and Lambert-shaded images over a smooth
// background; 2D joints are the model's projected COCO-17 joints.

#include <cstdint>
#include <string>
#include <vector>

#include "body/body_model.h"

namespace mshape::data {

struct Ssp3dFixtureOptions {
  std::vector<int> images_per_subject = {3, 4};  // one entry per subject
  uint64_t seed = 0;
  int image_size = 512;          // SSP-3D images are 512²
  double focal_length = 5000.0;  // SSP-3D's FOCAL_LENGTH
  double depth_min = 26.0;       // cam_trans z, metres
  double depth_max = 32.0;
  double beta_std = 1.0;
  double low_confidence_prob = 0.15;  // per joint: confidence drawn in [0, 0.02)
  bool write_images = true;           // images/<fname> (shaded); silhouettes always
};

struct Ssp3dFixture {
  std::string root;
  std::vector<std::string> fnames;
  std::vector<int> subject;  // [N] true subject of each row (0-based, rows in subject order)
};

// Writes root/labels.npz (every key), root/images/*.png, root/silhouettes/*.png.
Ssp3dFixture write_ssp3d_fixture(const std::string& root, body::BodyModel& model,
                                 const Ssp3dFixtureOptions& options);
// n_subjects subjects with images_per_subject images each.
Ssp3dFixture write_ssp3d_fixture(const std::string& root, body::BodyModel& model, int n_subjects,
                                 int images_per_subject, uint64_t seed);

struct Pw3dFixtureOptions {
  int num_samples = 4;
  int num_sequences = 2;  // imageFiles/seq_XX/image_YYYYY.jpg
  uint64_t seed = 0;
  int image_width = 320;
  int image_height = 240;
  double focal_length = 500.0;
  double depth_min = 5.0;  // metres
  double depth_max = 6.5;
  double beta_std = 1.0;
  bool gender_as_int = false;  // gender as 0/1 integers instead of 'm'/'f'
  bool use_wh = false;         // write `wh` (pixels) instead of `scale` (/200)
  bool write_part = true;      // `part` [N,24,3] (COCO-mapped entries filled)
};

struct Pw3dFixture {
  std::string root;            // image root (imgname paths are relative to it)
  std::string npz_path;        // root/3dpw_test.npz
  std::string regressor_path;  // root/J_regressor_h36m.npy, [17,V] float64
  at::Tensor vertices;  // [N,V,3] float32 posed vertices (camera-frame orientation, no translation)
};

// Writes the npz (imgname, center, scale|wh, pose, shape, gender, part), the
// JPEG images, and an H36M-style regressor whose rows are the model's
// J_regressor rows of the matching SMPL joints (pelvis, hips, knees, ankles,
// spine, thorax, neck, head, shoulders, elbows, wrists).
Pw3dFixture write_pw3d_fixture(const std::string& root, body::BodyModel& model,
                               const Pw3dFixtureOptions& options = {});

}  // namespace mshape::data
