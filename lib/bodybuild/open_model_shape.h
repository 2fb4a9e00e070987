#pragma once
// Internal to the open body model builder (not a public API): the template
// skeleton and the implicit body shape it is extracted from. Split from
// open_model.cpp so the hand-tuned geometry compiles on its own.

#include <Eigen/Core>

#include <array>
#include <memory>

#include "body/smpl_tree.h"

namespace mshape::body::open_detail {

constexpr int kJoints = int(kNumJoints);
// Sole height of the template (SMPL's neutral template spans y in [-1.15, 0.55]).
constexpr double kSoleY = -1.15;

struct Skeleton {
  std::array<Eigen::Vector3d, kJoints> joint;  // rest joints, metres, SMPL order
  Eigen::Vector3d head_top, finger_tip_l, toe_tip_l;
};
Skeleton template_skeleton();
// End point of part j's bone (part j = the region moved by joint j).
Eigen::Vector3d bone_end(const Skeleton& s, int j);

struct Frame {
  Eigen::Vector3d d, e1, e2;  // bone direction and two perpendiculars (e2 is the "z-ish" one)
};
Frame bone_frame(const Eigen::Vector3d& dir);

// The body as a smooth union of primitives; field() < 0 inside (approximately
// a signed distance in metres near the surface).
class BodyShape {
 public:
  explicit BodyShape(const Skeleton& s);
  ~BodyShape();
  double field(const Eigen::Vector3d& p) const;
  // Central-difference gradient of field().
  Eigen::Vector3d gradient(const Eigen::Vector3d& p, double h = 1e-4) const;
  // SMPL part (0..23) owning surface point p: its nearest primitive.
  int owner(const Eigen::Vector3d& p) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace mshape::body::open_detail
