#pragma once
// Training losses of the paper (Sec. 3.4):
//   L = L_NLL + λ_glob L_glob + λ_2D L_2D
// L_NLL  (Eqn. 5): diagonal-Gaussian negative log-likelihood of the true θ, β;
// L_glob (Eqn. 6): squared Frobenius distance between R(γ) and R(γ̂);
// L_2D   (Eqns. 7-8): squared 2D reprojection error of B reparameterised
//         samples (θ̂ⁱ, β̂ⁱ) ~ p(θ, β | X), masked by the joint visibility ω.
// The pure terms below work on tensors; losses that need the body model are
// composed in the training code (pipeline), which owns the body layer.
// Every term returns one value per batch element ([B]); reduce with mean().

#include <torch/types.h>

#include "core/options.h"

namespace mshape::model {

// Which prediction L_2D (Eqn. 8) reprojects.
//   kSamples (paper, Eqn. 7): S reparameterised samples of (θ, β). The term
//     then also pulls σθ and σβ down (a wider sample cloud misses the joints
//     more), so with a large λ_2D the learnt σ is narrower than the NLL's
//     optimum.
//   kMean: the mean (μθ, μβ) only. σ is left to the NLL alone.
enum class ReprojectionOn { kSamples, kMean };
MSHAPE_ENUM_NAMES(ReprojectionOn, {ReprojectionOn::kSamples, "samples"},
                  {ReprojectionOn::kMean, "mean"})

struct LossOptions {
  double lambda_glob = 1.0;  // weight of L_glob (paper: unspecified)
  double lambda_2d = 1.0;    // weight of L_2D (paper: unspecified)
  // Weight of the β part of L_NLL (paper: 1, one NLL over θ and β). Once the
  // 69 pose variances shrink, their 1/σ² terms dominate the shared encoder's
  // gradient and the 10 shape dimensions learn slowly; > 1 rebalances.
  double lambda_shape = 1.0;
  // Weight of a vertex-space shape term (not in the paper; 0 = off): the
  // PVE-T-SC, in millimetres, between the T-pose bodies of μβ and the true β
  // (the validation metric itself). The NLL weighs every β unit alike, but
  // after scale correction one unit of β1..β4 of the open body model moves
  // the surface 5-6 mm and one of β5..β10 only 1.3-2.5 mm; this term spends
  // the encoder's capacity where the metric is. Only μβ gets its gradient.
  double lambda_vertex = 0.0;
  // Weight of a 3D joint term (not in the paper; 0 = off; the successor
  // HierProb3D's second stage has one): the mean distance, in millimetres,
  // between the 23 root-relative chain joints of the mean prediction
  // (μθ, μβ) and of the truth (θ, β), both posed without γ, i.e. in the body
  // frame. The NLL weighs each axis-angle unit by 1/σ², wherever it sits on
  // the kinematic chain; this term weighs each by how far it moves the joints,
  // which is what PA-MPJPE measures. γ is left to L_glob. Only μθ and μβ get
  // its gradient, so σ stays the NLL's.
  double lambda_joints3d = 0.0;
  int num_samples = 8;  // B reparameterised samples for L_2D (successor: 8)
  // L_2D on the samples (paper) or on the mean; num_samples is unused for mean.
  ReprojectionOn j2d_on = ReprojectionOn::kSamples;
  void visit(OptionsVisitor& v) {
    v.field("lambda_glob", lambda_glob);
    v.field("lambda_2d", lambda_2d);
    v.field("lambda_shape", lambda_shape);
    v.field("lambda_vertex", lambda_vertex);
    v.field("lambda_joints3d", lambda_joints3d);
    v.field("num_samples", num_samples);
    v.field("j2d_on", j2d_on);
  }
  void check() const;
};

// Eqn. 5 per sample: Σ_i log(2π σ²_i) + (x_i − μ_i)² / σ²_i.
// mean, log_var, target: [B,D] -> [B].
torch::Tensor gaussian_nll(const torch::Tensor& mean, const torch::Tensor& log_var,
                           const torch::Tensor& target);

// Eqn. 6 per sample: ‖R_target − R_pred‖²_F. [B,3,3] x2 -> [B].
torch::Tensor rotation_frobenius_loss(const torch::Tensor& rotmat_pred,
                                      const torch::Tensor& rotmat_target);

// Reparameterisation trick (Kingma & Welling): μ + exp(½ log σ²) ⊙ ε with
// ε ~ N(0, I) drawn from `generator` (may be undefined: global generator).
// mean, log_var: [B,D] -> [B,S,D], differentiable w.r.t. mean and log_var.
torch::Tensor sample_gaussian(const torch::Tensor& mean, const torch::Tensor& log_var,
                              int num_samples, c10::optional<at::Generator> generator = {});

// Eqn. 8 per sample, averaged over the S samples (so λ_2D does not depend on S):
// (1/S) Σ_i Σ_j ω_j ‖J_j − Ĵⁱ_j‖². pred [B,S,J,2], target [B,J,2], visibility [B,J]
// (0/1 float) -> [B].
torch::Tensor reprojection_loss(const torch::Tensor& joints2d_pred,
                                const torch::Tensor& joints2d_target,
                                const torch::Tensor& visibility);

}  // namespace mshape::model
