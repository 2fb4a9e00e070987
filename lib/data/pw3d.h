#pragma once
// 3DPW (von Marcard et al., ECCV 2018) test set in the SPIN-style
// preprocessed npz (https://github.com/nkolot/SPIN, data/dataset_extras/
// 3dpw_test.npz; images from https://virtualhumans.mpi-inf.mpg.de/3DPW/),
// and the 14-joint evaluation skeleton (REFERENCE.md "Metrics").
//
// npz keys: imgname [N] strings (paths relative to the image root, e.g.
// "imageFiles/downtown_arguing_00/image_00000.jpg"); center [N,2] (x, y)
// pixels; scale [N] (box side = 200 * scale pixels, SPIN's convention, the
// 1.2 margin already included) or wh [N] (box side in pixels); pose [N,72]
// SMPL axis-angle, global orientation first, in the camera frame; shape
// [N,10]; gender [N] as 'm'/'f' strings or integers 0 = male / 1 = female
// (SPIN's base_dataset convention). Optional 2D joints: part [N,24,3] (SPIN's
// 24 joints, (x, y, confidence)) or openpose [N,25,3] (BODY_25); both are
// converted to COCO-17 (x, y, confidence) for proxies.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/options.h"

namespace mshape::data {

constexpr const char* kPw3dUrl = "https://virtualhumans.mpi-inf.mpg.de/3DPW/";
constexpr const char* kSpinUrl = "https://github.com/nkolot/SPIN";

// Rows of the H36M regressor's 17 joints that form the 14 LSP evaluation
// joints (SPIN's H36M_TO_J14).
constexpr std::array<int, 14> kH36mToLsp14 = {6, 5, 4, 1, 2, 3, 16, 15, 14, 11, 12, 13, 8, 10};
// COCO-17 from SPIN's 24 "part" joints and from OpenPose BODY_25.
constexpr std::array<int, 17> kSpin24ToCoco = {19, 20, 21, 22, 23, 9, 8, 10, 7,
                                               11, 6,  3,  2,  4,  1, 5, 0};
constexpr std::array<int, 17> kOpenpose25ToCoco = {0, 16, 15, 18, 17, 5,  2,  6, 3,
                                                   7, 4,  12, 9,  13, 10, 14, 11};

// Which 2D joints feed joints2d_coco (Pw3dOptions::joints2d).
enum class Pw3dJoints2d { kAuto, kPart, kOpenpose, kNone };
MSHAPE_ENUM_NAMES(Pw3dJoints2d, {Pw3dJoints2d::kAuto, "auto"}, {Pw3dJoints2d::kPart, "part"},
                  {Pw3dJoints2d::kOpenpose, "openpose"}, {Pw3dJoints2d::kNone, "none"})

struct Pw3dOptions {
  std::string npz_path;     // SPIN-style npz; empty: <image_root>/3dpw_test.npz
  std::string image_root;   // folder the imgname paths are relative to
  bool check_files = true;  // every image must exist
  // Which 2D joints feed joints2d_coco: "auto" (part, else openpose, else
  // none), "part", "openpose" or "none".
  Pw3dJoints2d joints2d = Pw3dJoints2d::kAuto;
  void visit(OptionsVisitor& v) {
    v.field("npz_path", npz_path);
    v.field("image_root", image_root);
    v.field("check_files", check_files);
    v.field("joints2d", joints2d);
  }
  void check() const;
};

struct Pw3dDataset {
  std::string image_root;
  std::string npz_path;
  std::vector<std::string> imgnames;  // [N]
  at::Tensor center;                  // [N,2] float32 (x, y) pixels
  at::Tensor box_size;          // [N] float32 pixels, side of the square crop (200 * scale, or wh)
  at::Tensor pose;              // [N,72] float32 axis-angle, global orientation first
  at::Tensor shape;             // [N,10] float32
  std::vector<char> genders;    // [N] 'm' or 'f'
  at::Tensor joints2d_coco;     // [N,17,3] float32 (x, y, confidence), or undefined
  std::string joints2d_source;  // "part", "openpose" or "" (none)

  int64_t size() const { return int64_t(imgnames.size()); }
  std::string image_path(int64_t i) const;  // image_root/imgname
};

// Loads and validates the npz (shapes, N consistent, genders, box sides > 0)
// and, with check_files, the images; one-line errors name the file and key,
// and a missing file says where 3DPW and the SPIN preprocessing come from.
Pw3dDataset load_pw3d(const Pw3dOptions& options);

// J_regressor_h36m.npy ([17,V], float32/float64, C or Fortran order), as
// float64 [17,V]; a missing file is an error naming it and its source (SPIN's
// data/J_regressor_h36m.npy).
at::Tensor load_h36m_regressor(const std::string& path, int64_t num_vertices);

// [...,17,3] H36M joints -> [...,14,3] LSP evaluation joints (kH36mToLsp14).
at::Tensor lsp14_from_h36m(const at::Tensor& h36m_joints);
// Regresses the 14 evaluation joints from posed vertices: vertices [B,V,3],
// regressor [17,V] (any float dtype; computed in the vertices' dtype) ->
// [B,14,3], same units as the vertices.
at::Tensor regress_lsp14(const at::Tensor& vertices, const at::Tensor& regressor);

}  // namespace mshape::data
