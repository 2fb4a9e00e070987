#include "pipeline/objective.h"

#include "core/torch_api.h"

#include "eval/metrics.h"
#include "geometry/projection.h"
#include "geometry/rotation.h"

namespace mshape::pipeline {

namespace {

// pose [B,S,69], betas [B,S,10] through the body's joints-only path with the
// prediction's shared γ̂ and camera -> [B,S,17,2] normalised image coordinates.
torch::Tensor project_joints2d(const model::Prediction& pred, body::BodyModelImpl& body,
                               const torch::Tensor& pose, const torch::Tensor& betas) {
  const auto b = pose.size(0), s = pose.size(1);
  // γ̂ as axis-angle: the raw output for the paper's parameterisation, the
  // (differentiable away from π) log map for 6D.
  const auto orient = pred.global_raw.size(1) == 3
                          ? pred.global_raw
                          : geometry::matrix_to_axis_angle(pred.global_rotmat);
  const auto out = body.forward_joints(betas.reshape({b * s, -1}), pose.reshape({b * s, -1}),
                                       orient.repeat_interleave(s, 0));
  // Body frame (y up) -> camera frame (y down, z forward): diag(1, −1, −1).
  const auto flip = torch::tensor({1.0, -1.0, -1.0}, out.coco_joints.options());
  const auto joints_cam = out.coco_joints * flip;  // [B*S,17,3]
  const auto uv = geometry::weak_perspective_project(joints_cam, pred.cam.repeat_interleave(s, 0));
  return uv.view({b, s, uv.size(1), 2});
}

}  // namespace

torch::Tensor sample_joints2d(const model::Prediction& pred, body::BodyModelImpl& body,
                              int num_samples, c10::optional<at::Generator> generator) {
  // Eqn. 7: θ̂ⁱ ~ p(θ|X), β̂ⁱ ~ p(β|X) by reparameterisation, γ̂ and c shared.
  const auto pose =
      model::sample_gaussian(pred.pose_mean, pred.pose_log_var, num_samples, generator);
  const auto betas =
      model::sample_gaussian(pred.shape_mean, pred.shape_log_var, num_samples, generator);
  return project_joints2d(pred, body, pose, betas);
}

torch::Tensor mean_joints2d(const model::Prediction& pred, body::BodyModelImpl& body) {
  return project_joints2d(pred, body, pred.pose_mean.unsqueeze(1), pred.shape_mean.unsqueeze(1));
}

torch::Tensor body_frame_joints(body::BodyModelImpl& body, const torch::Tensor& betas,
                                const torch::Tensor& pose) {
  const auto joints =
      body.forward_joints(betas, pose, torch::zeros({pose.size(0), 3}, pose.options())).joints;
  // The root is 0 by construction once subtracted: dropping it keeps the
  // mean over joints that can err (and the norm's gradient away from 0).
  return joints.slice(1, 1) - joints.slice(1, 0, 1);
}

LossTerms compute_objective(const model::Prediction& pred, const Targets& targets,
                            body::BodyModelImpl& body, const model::LossOptions& options,
                            c10::optional<at::Generator> generator) {
  LossTerms t;
  // Eqn. 5 over θ (69) and β (10); the β part weighted by λ_shape (1 = paper).
  t.nll = (model::gaussian_nll(pred.pose_mean, pred.pose_log_var, targets.pose) +
           options.lambda_shape *
               model::gaussian_nll(pred.shape_mean, pred.shape_log_var, targets.betas))
              .mean();
  // Eqn. 6.
  t.glob = model::rotation_frobenius_loss(pred.global_rotmat,
                                          geometry::axis_angle_to_matrix(targets.global_orient))
               .mean();
  t.total = t.nll + options.lambda_glob * t.glob;
  if (options.lambda_2d > 0) {
    // Eqn. 8, masked by ω; on the samples of Eqn. 7 (paper) or on the mean.
    const auto j2d = options.j2d_on == model::ReprojectionOn::kMean
                         ? mean_joints2d(pred, body)
                         : sample_joints2d(pred, body, options.num_samples, generator);
    t.j2d = model::reprojection_loss(j2d, targets.joints2d, targets.visibility).mean();
    t.total = t.total + options.lambda_2d * t.j2d;
  } else {
    t.j2d = torch::zeros({}, t.nll.options());
  }
  if (options.lambda_vertex > 0) {
    // Not in the paper: the validation metric on the mean shape. T-pose only
    // (no chain, no skinning), so it costs one [B,10]x[10,3V] product.
    t.vert = 1000.0 * eval::error_sc(body.tpose(pred.shape_mean).vertices,
                                     body.tpose(targets.betas).vertices)
                          .mean();
    t.total = t.total + options.lambda_vertex * t.vert;
  } else {
    t.vert = torch::zeros({}, t.nll.options());
  }
  if (options.lambda_joints3d > 0) {
    // Not in the paper (the successor's second stage has a 3D joint term):
    // body-frame MPJPE of the mean, so the limbs are weighed by how far they
    // move the joints rather than by 1/σ² per axis-angle unit (Eqn. 5).
    torch::Tensor truth;
    {
      torch::NoGradGuard no_grad;
      truth = body_frame_joints(body, targets.betas, targets.pose);
    }
    t.j3d = 1000.0 *
            eval::mean_point_error(body_frame_joints(body, pred.shape_mean, pred.pose_mean), truth)
                .mean();
    t.total = t.total + options.lambda_joints3d * t.j3d;
  } else {
    t.j3d = torch::zeros({}, t.nll.options());
  }
  return t;
}

}  // namespace mshape::pipeline
