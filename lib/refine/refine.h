#pragma once
// Test-time refinement: the network's per-image Gaussians are a learnt prior,
// and the body is fitted to the image's own 2D evidence under it (the idea of
// the paper's successor, HierProb3D, ICCV 2021; issue #15).
//
//   refine::RefineOptions opt;                       // in-class defaults
//   std::vector<refine::Target> targets = {refine::target_from_proxy(proxy)};
//   auto r = refine::refine_group(*body, prior, targets, /*groups=*/{0}, opt);
//   r.refined.pose_mean;   // [N,69], same fields as the network's (model/distributions.h)
//   r.images[0].status;    // RefineStatus::kRefined, or why the network's answer was kept
//
// What is optimised, per group of images of one person: θ_i, γ_i and the
// weak-perspective camera (s_i, t_i) of every image, and one β shared by the
// group. All in whitened coordinates around the network's answer, so that
// one Adam step size fits every parameter and the prior is ½‖z‖²:
//   θ_i = μθ_i + σθ_i ⊙ zθ_i              (σθ clamped to prior_max_pose_std)
//   β   = μ_PC + σ_PC ⊙ zβ / √w_β         (the group's product of Gaussians, Eqn. 4,
//                                          or the fusion the caller names below;
//                                          w_β = shape_prior_weight; σ clamped)
//   γ_i = γ̂_i + orient_std · zγ_i         (axis-angle offset)
//   s_i = ŝ_i · exp(camera_std · zs_i),  t_i = t̂_i + camera_std · zt_i
//
// Objective (a negative log posterior up to constants):
//   E = Σ_i ½ Σ_k c_ik ρ(‖π(J_ik) − j_ik‖ / (joint_std · R))            2D joints
//     + silhouette_weight · Σ_i ½ [ mean_v ρ(d_mask(π(v))/ (silhouette_std·R))
//                                 + mean_m ρ(min_v ‖m − π(v)‖ / (silhouette_std·R)) ]
//     + ½ Σ_i (‖zθ_i‖² + ‖zγ_i‖² + ‖zs_i‖² + ‖zt_i‖²) + ½ ‖zβ‖²        prior
// with π the training's weak-perspective projection into crop pixels
// (demo/fit.h's convention), or, for a target whose camera is known
// (Target::focal), that pinhole camera, J the body's COCO-17 joints, j the target
// joints with weights c (0 = not used), d_mask the distance transform of the
// target silhouette (0 inside), m points on the silhouette's boundary, and ρ
// the Geman–McClure-type robust kernel ρ(e) = e² / (1 + e²/τ²), τ = robust_scale
// (quadratic for small residuals, bounded by τ² for outliers).
//
// Loop: Adam at lr·(final_lr_factor)^(step/steps), at most `steps` steps.
// Each group stops on its own when its objective improved by less than
// `tolerance` (relative) over its last 10 steps, and is then held at its
// best iterate while the other groups go on; the loop ends when every group
// has stopped. Graduated non-convexity: τ starts at robust_start (nearly
// quadratic, so joints far from the network's answer pull instead of being
// written off as outliers) and shrinks geometrically to robust_scale over
// the first anneal_fraction of the steps. Each group's iterate with the
// lowest objective under the final τ is returned. Groups share no parameter
// and Adam is elementwise, so a group's answer does not depend on the other
// groups in the call (equal up to rounding; tested).
// Noisy evidence (noise_reference > 0): the groups with an image whose joint
// RMSE at the first fit's best iterate (accepted or not) is above
// noise_reference are fitted a second time from the network's answer, each
// of their images' data terms divided by T_i = max(1, (that RMSE /
// noise_reference)²) (ImageReport::temperature); the other groups keep their
// first fit. A group that met a non-finite value is not fitted again.
// Deterministic: no random draw anywhere (the silhouette's boundary points
// are a fixed stride subsample).
//
// Safety (never diverge, always say what happened, per image):
//  - fewer than min_joints usable joints: the image keeps the network's
//    answer (kTooFewJoints) and does not take part (no silhouette either);
//  - a non-finite or non-positive prior variance, or a non-finite mean:
//    kInvalidPrior, the network's answer;
//  - the group's objective not lowered, or a non-finite energy or gradient
//    of the group during the loop: kNoImprovement, the network's answer for
//    the whole group (the other groups go on).
//
// Uncertainty after refinement (pose_var, shape_var of `refined`): a diagonal
// Laplace approximation at the optimum, in the whitened coordinates:
// precision = 1 (prior) + the Gauss–Newton curvature of the 2D joint term
// (robust weights at the optimum) / laplace_temperature; σ²_post =
// σ²_prior / precision; for β
// with the network's σ_PC as the prior (w_β narrows the fit, not the
// reported spread): σ²_post = 1 / (σ_PC⁻² + curvature / temperature). The
// temperature (16) was chosen on the synthetic set's 1σ coverage: the plain
// curvature treats the 17 joints as independent exact measurements and is
// overconfident (coverage 0.53–0.59 instead of 0.683). The
// silhouette term is left out of the curvature: its chamfer over subsampled
// points is piecewise and its curvature would overstate the certainty
// (docs/refinement.md).

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "body/body_model.h"
#include "core/options.h"
#include "encoding/proxy.h"
#include "model/combine.h"
#include "model/distributions.h"

namespace mshape::refine {

struct RefineOptions {
  int steps = 100;                 // Adam steps at most
  double lr = 0.15;                // in whitened units (σ of the prior) per step
  double final_lr_factor = 0.1;    // lr decays geometrically to lr·factor at `steps`
  double tolerance = 1e-4;         // relative improvement over 10 steps below which it stops
  double joint_std = 0.01;         // 2D joint noise, fraction of the crop side
  double robust_scale = 4.0;       // τ: residuals beyond ~τ σ count as outliers
  double robust_start = 100.0;     // τ at the first step (graduated non-convexity, below)
  double anneal_fraction = 0.5;    // τ reaches robust_scale after this fraction of the steps
  double silhouette_weight = 10;   // 0: no silhouette term
  double silhouette_std = 0.01;    // silhouette distance scale, fraction of the crop side
  int silhouette_points = 256;     // boundary points of the target mask per image
  int silhouette_vertices = 800;   // vertices (fixed stride) for the mask-to-mesh distance
  double orient_std = 1.0;         // prior σ of the γ offset, radians (docs/refinement.md)
  double camera_std = 0.2;         // prior σ of log s and of t
  // The β prior's spread is σ_PC/√shape_prior_weight: β is weakly identified
  // by 2D joints (bone lengths in a weak-perspective view), and noisy joints
  // would otherwise drag it (docs/refinement.md, the corrupted set).
  double shape_prior_weight = 10.0;  // measured: docs/refinement.md
  double prior_max_pose_std = 0.6;   // σθ used for whitening is clamped to this, radians
  double prior_max_shape_std = 2.5;  // σβ likewise
  // The Laplace posterior's data curvature is divided by this (> 1 widens the
  // refined spreads; 1 = the plain Gauss–Newton curvature).
  double laplace_temperature = 16.0;  // measured: docs/refinement.md
  int min_joints = 4;              // fewer usable target joints: the network's answer is kept
  double min_joint_weight = 1e-3;  // target joints with a weight below this are not used
  // Noisy evidence, tempered (0: off). The fit is run once; an image whose
  // 2D joints it could not bring within noise_reference (joint RMSE, a
  // fraction of the crop side) is taken to carry noisier evidence than
  // joint_std / silhouette_std say, and the fit is run again from the
  // network's answer with that image's joint and silhouette terms divided by
  // T_i = max(1, (rmse_i / noise_reference)²), as if both σ were √T_i times
  // wider. Only groups with an image over the reference are fitted again
  // (all of their images: they share β); the others keep their first fit.
  // docs/refinement.md "Noisy evidence".
  double noise_reference = 0;
  void visit(OptionsVisitor& v) {
    v.field("steps", steps);
    v.field("lr", lr);
    v.field("final_lr_factor", final_lr_factor);
    v.field("tolerance", tolerance);
    v.field("joint_std", joint_std);
    v.field("robust_scale", robust_scale);
    v.field("robust_start", robust_start);
    v.field("anneal_fraction", anneal_fraction);
    v.field("silhouette_weight", silhouette_weight);
    v.field("silhouette_std", silhouette_std);
    v.field("silhouette_points", silhouette_points);
    v.field("silhouette_vertices", silhouette_vertices);
    v.field("orient_std", orient_std);
    v.field("camera_std", camera_std);
    v.field("shape_prior_weight", shape_prior_weight);
    v.field("prior_max_pose_std", prior_max_pose_std);
    v.field("prior_max_shape_std", prior_max_shape_std);
    v.field("laplace_temperature", laplace_temperature);
    v.field("min_joints", min_joints);
    v.field("min_joint_weight", min_joint_weight);
    v.field("noise_reference", noise_reference);
  }
  void check() const;
};

// The preset `eval` refines with on every dataset (pipeline::EvalOptions::
// refinement): RefineOptions' defaults, which are the demo's and were tuned
// on photos, except two chosen on the synthetic set (docs/refinement.md
// "Noisy evidence"). Evidence rendered from the true body fits a clean
// image's joints to ~0.005 of the crop side, so the network's own β prior is
// enough (shape_prior_weight 1); a corrupted image's cannot be fitted so
// close, and the tempered second fit (noise_reference 0.007) keeps its noise
// out of β and θ.
inline RefineOptions evaluation_preset() {
  RefineOptions o;
  o.shape_prior_weight = 1.0;
  o.noise_reference = 0.007;
  return o;
}

// The 2D evidence of one image, in the crop frame of its proxy (R x R pixels,
// the continuous pixel frame of render/camera.h).
struct Target {
  int resolution = 0;
  std::array<float, 17 * 2> joints{};  // COCO-17 (u, v), crop pixels
  std::array<float, 17> weight{};      // per joint, >= 0 (0: not used)
  std::vector<float> silhouette;       // [R*R] row-major, person where > 0.5 (may be empty)
  // The crop's camera, when known. focal = 0 (default): π is the training's
  // weak-perspective projection. focal > 0: a pinhole camera of focal length
  // `focal` and principal point `principal`, both in normalised crop
  // coordinates (n = 2u/R − 1: focal = 2·f_px/R, principal = 2·c_px/R − 1),
  // with the body at the depth its weak-perspective scale implies
  // (t_z = focal/s): n = c + (s·(xy + t) − c) / (1 + s·z/focal), z the point's
  // camera-frame depth offset. Equal to the weak-perspective n at z = 0.
  double focal = 0;
  std::array<double, 2> principal{0.0, 0.0};
};

// From the front end's proxy: the joints it drew (Proxy::visible) with their
// confidence clamped to [0, 1] as weight, and its silhouette channel.
Target target_from_proxy(const encoding::Proxy& proxy);
// From a proxy tensor [18,R,R] float32 CPU (the network's input: channel 0
// silhouette, 1..17 heatmaps): each joint at its heatmap's maximum with a
// parabolic sub-pixel offset, weight 1; an all-zero heatmap (the joint was
// dropped) gives weight 0.
Target target_from_tensor(const at::Tensor& proxy);

enum class RefineStatus {
  kRefined,        // fitted
  kTooFewJoints,   // fewer than min_joints usable joints: network's answer
  kInvalidPrior,   // a non-finite or non-positive variance / non-finite mean: network's answer
  kNoImprovement,  // the objective did not go down (or went non-finite): network's answer
};
const char* status_name(RefineStatus s);  // "refined", "too_few_joints", ...

struct ImageReport {
  RefineStatus status = RefineStatus::kRefined;
  std::string reason;         // one line for kTooFewJoints / kInvalidPrior / kNoImprovement
  int joints_used = 0;
  double energy_before = 0;   // this image's share of E at the network's answer (data + prior)
  double energy_after = 0;    // and at the returned answer
  double joint_rmse_before = 0, joint_rmse_after = 0;  // crop-side fractions, used joints (weighted)
  // T_i of the tempered second fit (noise_reference > 0) that gave this
  // answer; 1: the first, untempered fit's (or no fit).
  double temperature = 1;
};

struct RefineResult {
  // Same fields, shapes and meanings as the network's (CPU float32).
  // shape_mean/shape_var: every image of a group carries the group's β and
  // its posterior variance (images kept at the network's answer carry their own).
  model::Distributions refined;
  std::vector<ImageReport> images;  // [N]
  int steps = 0;                    // Adam steps run (the first fit's plus any second fit's)
  double seconds = 0;
};

// body: float32 or float64, any device; the network's prior: `prior` [N,...]
// (any device; its cam must have s > 0); targets [N] (one per image, in the
// prior's order); group_of [N]: the group index of each image (images of one
// person share β). Groups are refined independently (batched together).
// Throws (TORCH_CHECK) on shapes that do not match; never on bad data.
// Runs with autograd on even under the caller's NoGradGuard; the body
// module's own parameters and buffers get no gradient.
// shape_combination: how a group's β prior (μ_PC, σ_PC above) is fused from
// its images' Gaussians (model/combine.h): the paper's product by default;
// the demo passes its own `combine`, so that its refined shape starts from
// the fused shape it reports. kPcPrior needs shape_prior_var, the network's
// training prior variance (ModelInfo::shape_prior_var), and throws without.
RefineResult refine_group(body::BodyModelImpl& body, const model::Distributions& prior,
                          const std::vector<Target>& targets, const std::vector<int64_t>& group_of,
                          const RefineOptions& options,
                          model::ShapeCombination shape_combination = model::ShapeCombination::kPc,
                          double shape_prior_var = 0);

}  // namespace mshape::refine
