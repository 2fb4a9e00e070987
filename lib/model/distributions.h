#pragma once
// Per-image distributions over body parameters: what the network predicts for
// each proxy (pipeline::Predictor::distributions) and what test-time
// refinement (refine/refine.h) returns after fitting them to the image, with
// the same fields, shapes and meanings.

#include <cstdint>

#include <ATen/core/Tensor.h>

namespace mshape::model {

// N images, NB shape coefficients. CPU float32 unless a producer says otherwise.
struct Distributions {
  at::Tensor shape_mean;     // [N,NB] μβ
  at::Tensor shape_var;      // [N,NB] σ²β
  at::Tensor pose_mean;      // [N,69] μθ, axis-angle of joints 1..23, radians
  at::Tensor pose_var;       // [N,69] σ²θ, radians²
  at::Tensor global_orient;  // [N,3] axis-angle γ, body frame (camera via render/camera.h's flip)
  at::Tensor cam;            // [N,3] weak-perspective (s, tx, ty)
  int64_t size() const { return shape_mean.defined() ? shape_mean.size(0) : 0; }
};

}  // namespace mshape::model
