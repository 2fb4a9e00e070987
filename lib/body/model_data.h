#pragma once
// SMPL-format body model files (.npz, see docs/body_models.md) and their
// in-memory form.
//
// npz layout (official SMPL after scripts/convert_smpl_pkl.py, or the open
// body model): v_template [V,3]; shapedirs [V,3,NB] (NB >= num_betas, e.g. 10
// in SMPL v1.0, 300 in v1.1; sliced); posedirs [V,3,207]; J_regressor [24,V]
// (dense); weights [V,24]; kintree_table [2,24] (row 0 = parents, entry 0 is
// 4294967295 or -1 = "no parent"); f [F,3]. Float arrays may be float32 or
// float64, integer arrays int32/int64/uint32. Optional: part_labels [V]
// (0..23, e.g. the DensePose parts) and coco_face_vertex_ids [5] (nose,
// l-eye, r-eye, l-ear, r-ear vertex ids, COCO order).

#include <array>
#include <cstdint>
#include <string>

#include <ATen/core/Tensor.h>

#include "body/smpl_tree.h"  // kNumJoints, kSmplParents

namespace mshape::body {

constexpr int64_t kNumPoseBlend = 207;  // 23 joints x 9 rotation entries
constexpr int64_t kNumCocoJoints = 17;
constexpr int64_t kSmplNumVertices = 6890;

// Official SMPL vertex ids of the COCO face keypoints in COCO order
// (nose, l-eye, r-eye, l-ear, r-ear); used when a 6890-vertex file has no
// coco_face_vertex_ids key.
constexpr std::array<int64_t, 5> kSmplCocoFaceVertexIds = {332, 2800, 6260, 583, 4071};
// SMPL chain joints of COCO keypoints 5..16 (l/r shoulder, elbow, wrist, hip,
// knee, ankle).
constexpr std::array<int64_t, 12> kCocoBodyJointIds = {16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8};

// The model as loaded: CPU tensors, float64 master copy (file precision kept).
struct BodyModelData {
  at::Tensor v_template;            // [V,3] float64, metres, rest (T) pose
  at::Tensor shapedirs;             // [V,3,NB] float64
  at::Tensor posedirs;              // [V,3,207] float64
  at::Tensor J_regressor;           // [24,V] float64
  at::Tensor weights;               // [V,24] float64, skinning weights
  at::Tensor parents;               // [24] int64, parents[0] = -1, parents[i] < i
  at::Tensor faces;                 // [F,3] int64
  at::Tensor part_labels;           // [V] int64 in 0..23, or undefined if not in the file
  at::Tensor coco_face_vertex_ids;  // [5] int64, or undefined if not in the file
  std::string source;               // file it came from (for messages), or a description

  int64_t num_vertices() const;
  int64_t num_betas() const;
  int64_t num_faces() const;
};

// Loads and validates an SMPL-format npz; every key's shape, dtype and index
// range is checked, with one-line errors such as
//   "smpl.npz: key 'weights': expected shape [V,24] with V=6890, got [6890,23]".
// shapedirs is sliced to its first `num_betas` components (error if fewer).
BodyModelData load_body_model(const std::string& path, int64_t num_betas = 10);

// Validates in-memory data the same way (shapes, ranges, parents order);
// `what` names the data in messages.
void validate_body_model(const BodyModelData& data, const std::string& what);

// Writes `data` in the npz layout above (kintree_table as int64 with
// 4294967295 for the root, like the official files; optional keys when
// defined). Float arrays are written as float64, or float32 if `as_float32`.
void save_body_model(const std::string& path, const BodyModelData& data, bool as_float32 = false);

// COCO face keypoint vertex ids [5] int64: the file's key, else the official
// SMPL ids when V == 6890; throws a clear error naming the source otherwise.
at::Tensor resolve_coco_face_vertex_ids(const BodyModelData& data);
bool has_coco_face_vertex_ids(const BodyModelData& data);

// Part labels [V] int64 in 0..23: the file's part_labels when present, else
// argmax of the skinning weights (one part per chain joint).
at::Tensor resolve_part_labels(const BodyModelData& data);

// Extra joint regressor from .npy, [J,V] (float32/float64, C or Fortran
// order, e.g. J_regressor_h36m.npy 17x6890), as float64. Checks V.
at::Tensor load_joint_regressor(const std::string& path, int64_t num_vertices);

}  // namespace mshape::body
