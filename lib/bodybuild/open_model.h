#pragma once
// The open body model: a human body model built by the project itself and
// saved in the exact SMPL npz layout, so the same loader and LBS layer serve
// it and the official SMPL. It is the embedded default of every app.
//
// Route (details and justification in docs/body_models.md, "Open body model"):
//  1. template surface = smooth union of tapered elliptical tubes and
//     ellipsoids sized from anthropometric tables, sampled on a grid,
//     extracted by marching tetrahedra, decimated (QEM), then edge-flipped
//     and relaxed back onto the implicit surface;
//  2. every vertex is expressed in the local frames of the segments that skin
//     it; a body with other anthropometric parameters (segment lengths,
//     regional girths, widths) re-places the vertices from those local
//     coordinates, so all bodies share one topology. That map is affine in
//     the parameters, so the PCA of a sampled population is computed exactly
//     from the parameter covariance;
//  3. 10 PCA directions scaled by sqrt(eigenvalue): beta ~ N(0, I) gives the
//     population; 4. skinning weights diffused over the mesh from part
//     labels; J_regressor rows are convex weights over a vertex ring at each
//     joint, fitted so regressed joints follow the mean and every direction.
// Deterministic for a given seed (own RNG transforms; no std:: distributions).

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <string>

#include "body/default_model.h"  // kDefaultBodyModelPath, where the built model goes
#include "body/smpl_tree.h"
#include "bodybuild/mesh_ops.h"
#include "core/options.h"
#include "io/npy.h"

namespace mshape::body {

constexpr int kOpenNumJoints = int(kNumJoints);
// SMPL joint names, SMPL order (parents: kSmplParents, body/smpl_tree.h).
extern const std::array<const char*, kOpenNumJoints> kOpenJointNames;

struct OpenBodyOptions {
  int64_t seed = 0;                      // population sampling seed
  int population = 4000;                 // bodies sampled for the PCA (half male, half female)
  int num_betas = 10;                    // shape directions kept
  double grid_spacing = 0.01;            // m, iso-surface sampling step
  int target_vertices = 6000;            // after decimation (3,000..8,000)
  int relax_iterations = 6;              // per round (2 rounds) of relaxation onto the surface
  int weight_diffusion_iterations = 14;  // skinning-weight smoothing over the mesh graph
  void visit(OptionsVisitor& v);
  void check() const;
};

struct OpenBodyModel {
  Eigen::MatrixXd v_template;   // [V,3] metres, population mean, T-pose
  Eigen::MatrixXd shapedirs;    // [3V,B]; row 3*v+c, column k = direction k (metres per sigma)
  Eigen::MatrixXd J_regressor;  // [24,V], rows convex
  Eigen::MatrixXd weights;      // [V,24], rows convex
  Eigen::MatrixXi faces;        // [F,3], outward (counter-clockwise seen from outside)
  std::array<int, kOpenNumJoints> parents = kSmplParents;
  Eigen::VectorXi part_labels;                // [V] in 0..23 (argmax of weights)
  std::array<int, 5> coco_face_vertex_ids{};  // nose, l-eye, r-eye, l-ear, r-ear
  Eigen::VectorXd explained_variance_ratio;   // [B], of the population's total variance
  Eigen::MatrixXd rest_joints_designed;       // [24,3] anatomical joints of the mean body

  int num_vertices() const { return static_cast<int>(v_template.rows()); }
  int num_betas() const { return static_cast<int>(shapedirs.cols()); }
  // Rest-pose vertices [V,3] for shape coefficients betas [<=B].
  Eigen::MatrixXd shaped_vertices(const Eigen::VectorXd& betas) const;
  // Rest joints [24,3] = J_regressor * shaped_vertices(betas).
  Eigen::MatrixXd rest_joints(const Eigen::VectorXd& betas) const;
};

// Builds the model (about a second or two on one core).
OpenBodyModel build_open_body_model(const OpenBodyOptions& opt = {});

// SMPL npz layout: v_template [V,3] f4, shapedirs [V,3,B] f4, posedirs
// [V,3,207] f4 (all zero: the open model has no pose correctives),
// J_regressor [24,V] f4 (dense), weights [V,24] f4, kintree_table [2,24] i8
// (root parent 4294967295, as in converted SMPL files), f [F,3] i8; extra keys
// part_labels [V] i8 and coco_face_vertex_ids [5] i8.
io::Npz open_body_model_to_npz(const OpenBodyModel& model);
void save_open_body_model(const std::string& path, const OpenBodyModel& model);

// Height (top of head to sole) of a rest-pose vertex set [V,3], metres.
double stature(const Eigen::MatrixXd& vertices);

}  // namespace mshape::body
