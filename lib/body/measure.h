#pragma once
// Tape measurements of a body mesh (paper Table 3 and supplementary
// "Tape measurement normalisation by height"): circumferences of planar
// cross-sections of the zero-pose (T-pose) mesh at landmarks placed from the
// 24 SMPL chain joints, so they work for any SMPL-format topology (official
// SMPL, the open body model) without per-topology vertex ids.
//
// Frame: the SMPL body frame (y up, facing +z, the body's left at +x), metres.
// A circumference is the perimeter of the convex hull of one closed
// cross-section loop, as a tape measure pulled taut spans concavities (e.g.
// between the buttocks). The loop used is the one that encloses the landmark
// point on the cutting plane, so arms near the chest plane or the other leg
// are never included.
//
// Landmarks (j = chain joint positions; hip = mean of joints 1, 2; shoulder =
// mean of 16, 17; span = shoulder.y - hip.y), horizontal planes through the
// torso axis (x, z of the mean of pelvis 0 and spine3 9, or of the plane's
// height interpolated between them):
//   chest   y = hip.y + 0.66 span  (nipple line: Drillis-Contini 0.720 H vs hip
//                                   joint 0.530 H and acromion 0.818 H)
//   waist   the smallest torso circumference for y in hip.y + [0.25, 0.55] span
//           (natural waist)
//   hips    the largest torso circumference for y in hip.y + [-0.25, 0.15] span
//           (buttocks)
// Limbs: planes normal to the bone, through points at fraction t along it:
//   biceps  max over t in [0.3, 0.7] of shoulder(16/17) -> elbow(18/19)
//   forearm max over t in [0.1, 0.5] of elbow -> wrist(20/21)
//   thigh   max over t in [0.25, 0.5] of hip(1/2) -> knee(4/5)
// (maxima as a tape finds the fullest girth; both sides measured and their
// mean reported). Limb loops must stay within 0.35 span of the bone point
// and a thigh's loop must not enclose the other thigh's axis, so a plane that
// also cuts the torso or the other leg is never counted.
//
// Scaling: the mesh height (max y - min y, top of head to sole) is rescaled to
// `height_cm` when it is > 0; otherwise measurements are in the mesh's own
// units converted to cm (metres * 100).

#include <Eigen/Core>

#include <string>
#include <utility>
#include <vector>

#include "core/options.h"

namespace mshape::body {

struct TapeOptions {
  double height_cm = 0.0;  // subject's true height; <= 0: no rescaling
  int search_steps = 13;   // planes tried within each search range (>= 2)
  void visit(OptionsVisitor& v) {
    v.field("height_cm", height_cm);
    v.field("search_steps", search_steps);
  }
  void check() const;
};

struct TapeMeasurements {
  double mesh_height_cm = 0;  // stature of the given mesh, before rescaling
  double scale = 1;           // applied factor (height_cm / mesh_height_cm, or 1)
  double height_cm = 0;       // stature after rescaling
  double chest_cm = 0, waist_cm = 0, hips_cm = 0;
  double biceps_cm = 0, forearm_cm = 0, thigh_cm = 0;  // mean of left and right
  double biceps_left_cm = 0, biceps_right_cm = 0;
  double forearm_left_cm = 0, forearm_right_cm = 0;
  double thigh_left_cm = 0, thigh_right_cm = 0;

  // (name, value) in a fixed order: height, chest, waist, hips, biceps,
  // forearm, thigh, then the per-side values.
  std::vector<std::pair<std::string, double>> named() const;
};

// One cross-section: the loop of the mesh's intersection with the plane
// {p : normal·(p - point) = 0} that encloses `point` (the innermost when
// nested). Returns false when no loop encloses it.
struct CrossSection {
  double hull_perimeter = 0;  // convex hull perimeter (the tape length), mesh units
  double loop_length = 0;     // length of the cut itself
  double area = 0;            // enclosed area (of the loop)
  int num_segments = 0;
};
bool cross_section(const Eigen::MatrixXd& vertices, const Eigen::MatrixXi& faces,
                   const Eigen::Vector3d& point, const Eigen::Vector3d& normal, CrossSection* out);

// Measurements of a rest-pose mesh: vertices [V,3] metres, faces [F,3],
// joints [24,3] metres (J_regressor · vertices). Throws mshape::Error when a
// landmark's cross-section cannot be found (not a human-shaped mesh) or the
// inputs have the wrong shapes.
TapeMeasurements tape_measurements(const Eigen::MatrixXd& vertices, const Eigen::MatrixXi& faces,
                                   const Eigen::MatrixXd& joints, const TapeOptions& options = {});

}  // namespace mshape::body
