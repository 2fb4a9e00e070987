#pragma once
// BodyModel: the differentiable SMPL-format body layer (LibTorch module).
//
//   mshape::body::BodyModelOptions opt;
//   opt.model_path = "data/body_models/smpl_neutral.npz";
//   mshape::body::BodyModel model(opt);
//   model->to(torch::kCUDA);                        // or ->to(torch::kFloat64)
//   auto out = model(betas, body_pose, global_orient, transl);
//   out.vertices;  // [B,6890,3]
//
// Every output is differentiable w.r.t. betas, body_pose, global_orient and
// transl. Buffers are kept as a float64 master copy, so ->to(dtype) never
// loses the file's precision (float32 -> float64 -> float32 round trips).
// The per-call work is LBS (lbs.h) with blend shapes concatenated into one
// GEMM and the joint regressor pre-multiplied into the shape space:
// J(β) = J_regressor·v_template + (J_regressor·shapedirs)·β.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/pimpl.h>

#include "body/model_data.h"
#include "core/options.h"

namespace mshape::body {

struct BodyModelOptions {
  std::string model_path;                     // SMPL-format .npz (model_data.h)
  int num_betas = 10;                         // leading shape components used
  std::vector<std::string> extra_regressors;  // .npy [J,V] each, e.g. J_regressor_h36m.npy
  bool coco_joints = true;    // compute COCO-17; needs the file's face ids or V = 6890
  bool fused_kernels = true;  // hand-written CPU kernels; false: plain torch ops only

  void visit(OptionsVisitor& v) {
    v.field("model_path", model_path);
    v.field("num_betas", num_betas);
    v.field("extra_regressors", extra_regressors);
    v.field("coco_joints", coco_joints);
    v.field("fused_kernels", fused_kernels);
  }
  void check() const;
};

struct BodyOutput {
  at::Tensor vertices;     // [B,V,3] metres; undefined from forward_joints()
  at::Tensor joints;       // [B,24,3] posed chain joints, metres
  at::Tensor coco_joints;  // [B,17,3] COCO-17 order; undefined if options.coco_joints is off
  std::vector<at::Tensor> extra_joints;  // [B,J_k,3] per extra regressor (from posed vertices)
};

class BodyModelImpl : public torch::nn::Module {
 public:
  // Loads options.model_path and options.extra_regressors.
  explicit BodyModelImpl(const BodyModelOptions& options);
  // From data already in memory (model_path is ignored); `extra_regressors`
  // are [J_k,V] tensors, appended after those named in the options.
  BodyModelImpl(BodyModelData data, const BodyModelOptions& options,
                std::vector<at::Tensor> extra_regressors = {});

  // Full forward. `betas` [B,NB]; `body_pose` [B,69] axis-angle of joints
  // 1..23; `global_orient` [B,3] axis-angle of the root; `transl` [B,3] or
  // undefined (zero). All of the module's dtype and device.
  BodyOutput forward(const at::Tensor& betas, const at::Tensor& body_pose,
                     const at::Tensor& global_orient, const at::Tensor& transl = {});

  // Joints only: kinematic chain plus skinning of just the vertices that
  // COCO face keypoints and extra regressors need (no full mesh). Same
  // results as forward() for joints, coco_joints and extra_joints.
  BodyOutput forward_joints(const at::Tensor& betas, const at::Tensor& body_pose,
                            const at::Tensor& global_orient, const at::Tensor& transl = {});

  // Zero pose (T-pose), no translation, without the chain or skinning:
  // vertices = (v_template + shapedirs·β)·Σ_j w_ij (equal to forward() at zero pose).
  BodyOutput tpose(const at::Tensor& betas);

  const BodyModelData& data() const { return data_; }  // float64 master, CPU
  int64_t num_betas() const { return num_betas_; }
  int64_t num_vertices() const { return data_.num_vertices(); }
  bool has_pose_blendshapes() const { return has_posedirs_; }
  const at::Tensor& faces() const { return faces_; }  // [F,3] int64, module device
  // Vertex ids the joints-only path skins (COCO face ids, extra regressor support).
  const at::Tensor& keypoint_vertex_ids() const { return sel_ids_; }
  at::ScalarType dtype() const;
  at::Device device() const;

  // Floating buffers are re-derived from the float64 master copy; integer
  // buffers only change device.
  void to(torch::Device device, torch::Dtype dtype, bool non_blocking = false) override;
  void to(torch::Dtype dtype, bool non_blocking = false) override;
  void to(torch::Device device, bool non_blocking = false) override;

 private:
  void build(std::vector<at::Tensor> extra);
  at::Tensor& add_float(const std::string& name, const at::Tensor& master64);
  at::Tensor& add_index(const std::string& name, const at::Tensor& index);
  void check_inputs(const char* fn, const at::Tensor& betas, const at::Tensor& body_pose,
                    const at::Tensor& global_orient, const at::Tensor& transl) const;
  struct Posed;
  Posed pose_chain(const at::Tensor& betas, const at::Tensor& body_pose,
                   const at::Tensor& global_orient);

  BodyModelOptions options_;
  BodyModelData data_;
  int64_t num_betas_ = 0;
  bool has_posedirs_ = false;
  bool has_coco_ = false;
  std::vector<int64_t> parents_;
  std::map<std::string, at::Tensor> master_;  // float64 CPU sources of floating buffers

  // Registered buffers (handles share storage with the registered tensors).
  // blend_dirs_: [3V, NB(+207)] (transposed, see build()); blend_packed_: its
  // copy for the AVX-512 kernel (body/blend_gemm.h; undefined where it cannot
  // run), a plain member, not a buffer: it is not model state.
  at::Tensor v_template_, faces_, blend_dirs_, joint_template_, joint_blend_, weights_,
      weight_sums_;
  at::Tensor parents_t_, coco_face_ids_, coco_body_ids_, blend_packed_;
  at::Tensor sel_ids_, sel_template_, sel_blend_, sel_weights_, coco_sel_pos_;
  std::vector<at::Tensor> extra_, extra_sel_;
};

TORCH_MODULE(BodyModel);

}  // namespace mshape::body
