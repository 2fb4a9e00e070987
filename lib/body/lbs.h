#pragma once
// Linear blend skinning (LBS) as pure tensor functions, independent of any
// model file: the building blocks of BodyModel (body_model.h) and a
// reference-style lbs() equivalent to smplx.lbs.lbs.
//
// All functions are differentiable (first order) w.r.t. their floating
// inputs, accept float32 or float64 on any device, and use fused CPU kernels
// (hand-written forward and backward) when `fused` is true and the tensors
// are on the CPU; otherwise plain torch ops (also used on CUDA, and where
// double backward is needed).

#include <cstdint>
#include <vector>

#include <ATen/core/Tensor.h>

namespace mshape::body {

// Pose blend-shape feature: (R_1..R_{J-1} − I) flattened row-major.
// `rot_mats` [B,J,3,3] -> [B,(J−1)·9].
at::Tensor pose_feature(const at::Tensor& rot_mats);

struct RigidTransforms {
  at::Tensor posed_joints;    // [B,J,3]: G_i applied to the origin (chain joint positions)
  at::Tensor rel_transforms;  // [B,J,3,4]: A_i = G_i − [0 | G_i·J_i] (maps rest to posed)
};

// Kinematic chain: G_i = G_parent(i)·[R_i | J_i − J_parent(i)], G_root = [R_0 | J_0].
// `rot_mats` [B,J,3,3] local joint rotations; `joints` [B,J,3] rest-pose joint
// positions; `parents` [J] with parents[0] = -1 and parents[i] < i.
RigidTransforms rigid_transform(const at::Tensor& rot_mats, const at::Tensor& joints,
                                const std::vector<int64_t>& parents, bool fused = true);

// Skinning: v_i = Σ_j w_ij A_j [v_posed_i; 1].
// `weights` [V,J]; `rel_transforms` [B,J,3,4]; `v_posed` [B,V,3] -> [B,V,3].
at::Tensor skin_vertices(const at::Tensor& weights, const at::Tensor& rel_transforms,
                         const at::Tensor& v_posed, bool fused = true);

struct LbsOutput {
  at::Tensor vertices;  // [B,V,3]
  at::Tensor joints;    // [B,J,3] posed chain joints
};

// Reference-layout LBS, the smplx lbs() contract (REFERENCE.md, in order):
// v_shaped = v_template + shapedirs·β; J = J_regressor·v_shaped;
// R = Rodrigues(θ) (smplx convention, angle = |θ + 1e-8|); v_posed = v_shaped +
// posedirs·pose_feature(R); chain; skin. `betas` [B,NB]; `pose` [B,J·3] axis-angle (root first);
// `v_template` [V,3]; `shapedirs` [V,3,NB]; `posedirs` [V,3,(J−1)·9]; `J_regressor` [J,V];
// `weights` [V,J]. Model tensors must have the dtype/device of `betas`.
LbsOutput lbs(const at::Tensor& betas, const at::Tensor& pose, const at::Tensor& v_template,
              const at::Tensor& shapedirs, const at::Tensor& posedirs,
              const at::Tensor& J_regressor, const std::vector<int64_t>& parents,
              const at::Tensor& weights, bool fused = true);

}  // namespace mshape::body
