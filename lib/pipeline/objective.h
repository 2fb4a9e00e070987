#pragma once
// The paper's training objective on a batch (Sec. 3.4):
//   L = L_NLL + λ_glob L_glob + λ_2D L_2D
// with L_2D computed on B reparameterised samples of (θ, β) (or, with
// loss.j2d_on = mean, on the mean) pushed through the body layer's
// joints-only path and the predicted weak-perspective camera.

#include <torch/types.h>

#include "body/body_model.h"
#include "model/head.h"
#include "model/losses.h"

namespace mshape::pipeline {

// Supervision for one batch (the synthetic generator's targets).
struct Targets {
  torch::Tensor pose;           // [B,69] axis-angle, radians
  torch::Tensor betas;          // [B,10]
  torch::Tensor global_orient;  // [B,3] axis-angle, body frame (y up, facing +z)
  torch::Tensor joints2d;       // [B,17,2] COCO-17, normalised: 2u/W − 1, 2v/H − 1
  torch::Tensor visibility;     // [B,17] 1 visible, 0 not (ω)
};

// Scalar loss terms (batch means); `total` carries the gradient. `vert` is
// the vertex-space shape term in mm (zero when loss.lambda_vertex is 0),
// `j3d` the body-frame 3D joint term in mm (zero when loss.lambda_joints3d
// is 0).
struct LossTerms {
  torch::Tensor total, nll, glob, j2d, vert, j3d;
};

// Computes the objective, plus λ_vertex · PVE-T-SC(T-pose(μβ), T-pose(β)) in
// mm when loss.lambda_vertex > 0, plus λ_joints3d · the mean distance of the
// 23 root-relative chain joints of (μθ, μβ) from those of (θ, β), both posed
// without γ, in mm, when loss.lambda_joints3d > 0 (model/losses.h). `body` must be on the
// prediction's device/dtype and have COCO joints enabled. The 2D term uses
// `options.num_samples` samples drawn from `generator` (undefined: the global
// generator). Predicted joints are taken from the body frame to the camera
// frame with the renderer's
// R_cam_from_body = diag(1, −1, −1) (render/camera.h) before projection, so
// they compare directly with image-space targets.
LossTerms compute_objective(const model::Prediction& pred, const Targets& targets,
                            body::BodyModelImpl& body, const model::LossOptions& options,
                            c10::optional<at::Generator> generator = {});

// Predicted 2D joints of `num_samples` samples: [B,S,17,2] normalised.
torch::Tensor sample_joints2d(const model::Prediction& pred, body::BodyModelImpl& body,
                              int num_samples, c10::optional<at::Generator> generator = {});
// Predicted 2D joints of the mean (μθ, μβ): [B,1,17,2] normalised
// (loss.j2d_on = mean).
torch::Tensor mean_joints2d(const model::Prediction& pred, body::BodyModelImpl& body);

// The 23 chain joints 1..23 of `pose` [B,69] and `betas` [B,10] posed without
// global rotation (body frame), relative to the root joint: [B,23,3] metres.
torch::Tensor body_frame_joints(body::BodyModelImpl& body, const torch::Tensor& betas,
                                const torch::Tensor& pose);

}  // namespace mshape::pipeline
