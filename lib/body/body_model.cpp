#include "body/body_model.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include <algorithm>
#include <set>

#include "body/blend_gemm.h"
#include "body/lbs.h"
#include "core/error.h"
#include "geometry/rotation.h"

namespace mshape::body {

namespace {

// The joints a full-mesh output derives from its vertices and skeleton joints:
// COCO-17 (face points from vertices, body points from joints) where the model
// has them, and one [B,J_k,3] set per extra regressor ([J_k, V] each).
void add_derived_joints(BodyOutput* out, bool has_coco, const at::Tensor& coco_face_ids,
                        const at::Tensor& coco_body_ids, const std::vector<at::Tensor>& extra) {
  if (has_coco)
    out->coco_joints = torch::cat(
        {out->vertices.index_select(1, coco_face_ids), out->joints.index_select(1, coco_body_ids)},
        1);
  for (const auto& r : extra) out->extra_joints.push_back(torch::matmul(r, out->vertices));
}

}  // namespace

void BodyModelOptions::check() const {
  MSHAPE_CHECK(num_betas > 0, "num_betas: must be positive, got ", num_betas);
}

struct BodyModelImpl::Posed {
  at::Tensor coeffs;  // [B,NB(+207)]: betas, then the pose feature when posedirs != 0
  RigidTransforms chain;
};

BodyModelImpl::BodyModelImpl(const BodyModelOptions& options) : options_(options) {
  options_.check();
  MSHAPE_CHECK(!options_.model_path.empty(), "body.model_path: no body model file given");
  data_ = load_body_model(options_.model_path, options_.num_betas);
  build({});
}

BodyModelImpl::BodyModelImpl(BodyModelData data, const BodyModelOptions& options,
                             std::vector<at::Tensor> extra_regressors)
    : options_(options), data_(std::move(data)) {
  options_.check();
  const std::string what = data_.source.empty() ? "body model data" : data_.source;
  validate_body_model(data_, what);
  MSHAPE_CHECK(data_.num_betas() >= options_.num_betas, what, ": key 'shapedirs': has ",
               data_.num_betas(), " shape components, ", options_.num_betas, " betas requested");
  auto to64 = [](const at::Tensor& t) { return t.to(torch::kCPU, torch::kFloat64).contiguous(); };
  data_.v_template = to64(data_.v_template);
  data_.shapedirs = to64(data_.shapedirs.narrow(2, 0, options_.num_betas));
  data_.posedirs = to64(data_.posedirs);
  data_.J_regressor = to64(data_.J_regressor);
  data_.weights = to64(data_.weights);
  for (auto& r : extra_regressors) r = to64(r);
  build(std::move(extra_regressors));
}

at::Tensor& BodyModelImpl::add_float(const std::string& name, const at::Tensor& master64) {
  master_[name] = master64.contiguous();
  // float32 is the default working dtype, like torch modules.
  return register_buffer(name, master_[name].to(torch::kFloat32));
}

at::Tensor& BodyModelImpl::add_index(const std::string& name, const at::Tensor& index) {
  return register_buffer(name, index.to(torch::kInt64).contiguous());
}

void BodyModelImpl::build(std::vector<at::Tensor> extra) {
  const std::string what = data_.source.empty() ? "body model data" : data_.source;
  num_betas_ = data_.num_betas();
  const int64_t v = data_.num_vertices(), nb = num_betas_;
  std::vector<at::Tensor> loaded;
  for (const auto& path : options_.extra_regressors)
    loaded.push_back(load_joint_regressor(path, v));
  extra.insert(extra.begin(), loaded.begin(), loaded.end());
  for (size_t k = 0; k < extra.size(); ++k)
    MSHAPE_CHECK(extra[k].dim() == 2 && extra[k].size(1) == v, what, ": extra regressor ", k,
                 " must be [J,V] with V=", v, ", got ", extra[k].sizes());

  parents_.assign(data_.parents.data_ptr<int64_t>(),
                  data_.parents.data_ptr<int64_t>() + data_.parents.numel());
  // Exactly-zero pose blend shapes (e.g. models without pose correctives) make
  // the [B,207]x[207,3V] GEMM, the largest one, pure waste: skip it.
  has_posedirs_ = data_.posedirs.abs().max().item<double>() > 0;

  // Blend shapes as rows of one matrix so v_posed is one GEMM:
  // v_posed = v_template + [β, pose_feature]·[shapedirs; posedirs].
  auto rows = [&](const at::Tensor& dirs) {  // [V,3,K] -> [K,3V]
    return dirs.permute({2, 0, 1}).reshape({dirs.size(2), -1});
  };
  auto blend = has_posedirs_ ? torch::cat({rows(data_.shapedirs), rows(data_.posedirs)}, 0)
                             : rows(data_.shapedirs);
  v_template_ = add_float("v_template", data_.v_template);
  // Stored transposed, [3V,K] row-major: OpenBLAS runs [B,K]·[K,3V] about 1.6x
  // faster with this operand layout (measured here: 5.1 vs 8.1 ms at B = 32).
  blend_dirs_ = add_float("blend_dirs", blend.t().contiguous());
  blend_packed_ = pack_blend_dirs(blend_dirs_);
  weights_ = add_float("weights", data_.weights);
  weight_sums_ = add_float("weight_sums", data_.weights.sum(1, /*keepdim=*/true));
  // J(β) = J_regressor·(v_template + S·β) = J_regressor·v_template + (J_regressor·S)·β.
  joint_template_ = add_float("joint_template", data_.J_regressor.mm(data_.v_template));
  joint_blend_ = add_float("joint_blend", data_.J_regressor.mm(data_.shapedirs.reshape({v, -1}))
                                              .view({kNumJoints, 3, nb})
                                              .permute({2, 0, 1})
                                              .reshape({nb, kNumJoints * 3}));
  faces_ = add_index("faces", data_.faces);
  parents_t_ = add_index("parents", data_.parents);

  // Vertices the joints-only path needs: COCO face keypoints and the support
  // of every extra regressor.
  std::set<int64_t> needed;
  has_coco_ = false;
  if (options_.coco_joints) {
    auto ids = resolve_coco_face_vertex_ids(data_);  // throws naming the file if unavailable
    coco_face_ids_ = add_index("coco_face_vertex_ids", ids);
    coco_body_ids_ = add_index(
        "coco_body_joint_ids",
        torch::tensor(std::vector<int64_t>(kCocoBodyJointIds.begin(), kCocoBodyJointIds.end())));
    for (int64_t i = 0; i < ids.numel(); ++i) needed.insert(ids[i].item<int64_t>());
    has_coco_ = true;
  }
  for (const auto& r : extra) {
    auto cols = r.abs().sum(0).nonzero().view(-1);
    for (int64_t i = 0; i < cols.numel(); ++i) needed.insert(cols[i].item<int64_t>());
  }
  std::vector<int64_t> sel(needed.begin(), needed.end());
  auto sel_t = torch::tensor(sel, torch::kInt64);
  sel_ids_ = add_index("keypoint_vertex_ids", sel_t);
  const int64_t s = static_cast<int64_t>(sel.size());
  sel_template_ = add_float("sel_template", data_.v_template.index_select(0, sel_t));
  sel_blend_ = add_float("sel_blend", blend.view({blend.size(0), v, 3})
                                          .index_select(1, sel_t)
                                          .reshape({blend.size(0), s * 3})
                                          .t()
                                          .contiguous());
  sel_weights_ = add_float("sel_weights", data_.weights.index_select(0, sel_t));
  if (has_coco_) {
    std::vector<int64_t> pos;
    for (int64_t i = 0; i < coco_face_ids_.numel(); ++i)
      pos.push_back(std::lower_bound(sel.begin(), sel.end(), coco_face_ids_[i].item<int64_t>()) -
                    sel.begin());
    coco_sel_pos_ = add_index("coco_sel_pos", torch::tensor(pos, torch::kInt64));
  }
  extra_.clear();
  extra_sel_.clear();
  for (size_t k = 0; k < extra.size(); ++k) {
    extra_.push_back(add_float("extra_regressor_" + std::to_string(k), extra[k]));
    extra_sel_.push_back(
        add_float("extra_regressor_sel_" + std::to_string(k), extra[k].index_select(1, sel_t)));
  }
  spdlog::debug("{}: BodyModel V={} betas={} pose blend shapes {} keypoint vertices {}", what, v,
                nb, has_posedirs_ ? "on" : "off (all zero)", s);
}

at::ScalarType BodyModelImpl::dtype() const { return v_template_.scalar_type(); }
at::Device BodyModelImpl::device() const { return v_template_.device(); }

void BodyModelImpl::to(torch::Device device, torch::Dtype dtype, bool non_blocking) {
  TORCH_CHECK(at::isFloatingType(dtype), "BodyModel.to: dtype must be floating point, got ", dtype);
  for (auto& item : named_buffers(/*recurse=*/false)) {
    auto it = master_.find(item.key());
    if (it != master_.end())
      item.value().set_data(it->second.to(device, dtype, non_blocking));
    else
      item.value().set_data(item.value().to(device, non_blocking));
  }
  blend_packed_ = pack_blend_dirs(blend_dirs_);  // undefined off CPU float32
}
void BodyModelImpl::to(torch::Dtype dtype, bool non_blocking) { to(device(), dtype, non_blocking); }
void BodyModelImpl::to(torch::Device device, bool non_blocking) {
  to(device, dtype(), non_blocking);
}

void BodyModelImpl::check_inputs(const char* fn, const at::Tensor& betas,
                                 const at::Tensor& body_pose, const at::Tensor& global_orient,
                                 const at::Tensor& transl) const {
  TORCH_CHECK(betas.defined() && betas.dim() == 2 && betas.size(1) == num_betas_, fn,
              ": argument 'betas' must be [B,", num_betas_, "], got ",
              betas.defined() ? betas.sizes() : at::IntArrayRef{});
  const int64_t b = betas.size(0);
  auto check = [&](const at::Tensor& t, const char* name, int64_t n) {
    TORCH_CHECK(t.defined() && t.dim() == 2 && t.size(0) == b && t.size(1) == n, fn, ": argument '",
                name, "' must be [B,", n, "] with B=", b, ", got ",
                t.defined() ? t.sizes() : at::IntArrayRef{});
  };
  check(body_pose, "body_pose", (kNumJoints - 1) * 3);
  check(global_orient, "global_orient", 3);
  if (transl.defined()) check(transl, "transl", 3);
  for (auto [t, name] : {std::pair{&betas, "betas"},
                         {&body_pose, "body_pose"},
                         {&global_orient, "global_orient"},
                         {&transl, "transl"}})
    if (t->defined())
      TORCH_CHECK(t->scalar_type() == dtype() && t->device() == device(), fn, ": argument '", name,
                  "' must be ", dtype(), " on ", device(), " like the model, got ",
                  t->scalar_type(), " on ", t->device());
}

BodyModelImpl::Posed BodyModelImpl::pose_chain(const at::Tensor& betas, const at::Tensor& body_pose,
                                               const at::Tensor& global_orient) {
  const int64_t b = betas.size(0);
  auto full_pose = torch::cat({global_orient, body_pose}, 1).view({b, kNumJoints, 3});
  auto rot = geometry::axis_angle_to_matrix_smplx(full_pose);  // [B,24,3,3]
  Posed p;
  p.coeffs = has_posedirs_ ? torch::cat({betas, pose_feature(rot)}, 1) : betas;
  auto joints =
      torch::addmm(joint_template_.view({1, -1}), betas, joint_blend_).view({b, kNumJoints, 3});
  p.chain = rigid_transform(rot, joints, parents_, options_.fused_kernels);
  return p;
}

BodyOutput BodyModelImpl::forward(const at::Tensor& betas, const at::Tensor& body_pose,
                                  const at::Tensor& global_orient, const at::Tensor& transl) {
  check_inputs("BodyModel.forward", betas, body_pose, global_orient, transl);
  const int64_t b = betas.size(0), v = num_vertices();
  Posed p = pose_chain(betas, body_pose, global_orient);
  auto v_posed = blend_shapes(v_template_.view({-1}), p.coeffs, blend_dirs_, blend_packed_);
  v_posed = v_posed.view({b, v, 3});
  BodyOutput out;
  out.vertices = skin_vertices(weights_, p.chain.rel_transforms, v_posed, options_.fused_kernels);
  out.joints = p.chain.posed_joints;
  if (transl.defined()) {
    out.vertices = out.vertices + transl.unsqueeze(1);
    out.joints = out.joints + transl.unsqueeze(1);
  }
  add_derived_joints(&out, has_coco_, coco_face_ids_, coco_body_ids_, extra_);
  return out;
}

BodyOutput BodyModelImpl::forward_joints(const at::Tensor& betas, const at::Tensor& body_pose,
                                         const at::Tensor& global_orient,
                                         const at::Tensor& transl) {
  check_inputs("BodyModel.forward_joints", betas, body_pose, global_orient, transl);
  const int64_t b = betas.size(0), s = sel_ids_.size(0);
  Posed p = pose_chain(betas, body_pose, global_orient);
  BodyOutput out;
  out.joints = p.chain.posed_joints;
  if (transl.defined()) out.joints = out.joints + transl.unsqueeze(1);
  if (s == 0) return out;
  // The same blend shapes and skinning, restricted to the needed vertices
  // (their posedirs rows included), so keypoints equal the full path's.
  auto v_posed =
      torch::addmm(sel_template_.view({1, -1}), p.coeffs, sel_blend_.t()).view({b, s, 3});
  auto verts = skin_vertices(sel_weights_, p.chain.rel_transforms, v_posed, options_.fused_kernels);
  if (transl.defined()) verts = verts + transl.unsqueeze(1);
  if (has_coco_)
    out.coco_joints = torch::cat(
        {verts.index_select(1, coco_sel_pos_), out.joints.index_select(1, coco_body_ids_)}, 1);
  for (const auto& r : extra_sel_) out.extra_joints.push_back(torch::matmul(r, verts));
  return out;
}

BodyOutput BodyModelImpl::tpose(const at::Tensor& betas) {
  TORCH_CHECK(betas.defined() && betas.dim() == 2 && betas.size(1) == num_betas_,
              "BodyModel.tpose: argument 'betas' must be [B,", num_betas_, "], got ",
              betas.defined() ? betas.sizes() : at::IntArrayRef{});
  TORCH_CHECK(betas.scalar_type() == dtype() && betas.device() == device(),
              "BodyModel.tpose: argument 'betas' must be ", dtype(), " on ", device(),
              " like the model, got ", betas.scalar_type(), " on ", betas.device());
  const int64_t b = betas.size(0), v = num_vertices();
  // Zero pose: R_i = I exactly (Rodrigues of 0), so the pose feature is 0,
  // A_i = [I | 0] and LBS reduces to (Σ_j w_ij)·v_shaped_i — the weight sum is
  // kept so the result equals forward() at zero pose even for files whose
  // weights sum to 1 only to float32 precision.
  BodyOutput out;
  out.vertices =
      torch::addmm(v_template_.view({1, -1}), betas, blend_dirs_.narrow(1, 0, num_betas_).t())
          .view({b, v, 3}) *
      weight_sums_;
  out.joints =
      torch::addmm(joint_template_.view({1, -1}), betas, joint_blend_).view({b, kNumJoints, 3});
  add_derived_joints(&out, has_coco_, coco_face_ids_, coco_body_ids_, extra_);
  return out;
}

}  // namespace mshape::body
