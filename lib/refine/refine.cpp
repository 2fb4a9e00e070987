#include "refine/refine.h"

#include "core/torch_api.h"
#include <torch/autograd.h>
#include <torch/nn/functional/vision.h>
#include <torch/optim/adam.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/timer.h"
#include "geometry/projection.h"

namespace mshape::refine {

void RefineOptions::check() const {
  MSHAPE_CHECK(steps >= 0 && steps <= 100000, "steps must be in [0, 100000], got ", steps);
  MSHAPE_CHECK(lr > 0 && std::isfinite(lr), "lr must be > 0, got ", lr);
  MSHAPE_CHECK(final_lr_factor > 0 && final_lr_factor <= 1, "final_lr_factor must be in (0, 1]");
  MSHAPE_CHECK(tolerance >= 0, "tolerance must be >= 0");
  MSHAPE_CHECK(joint_std > 0, "joint_std must be > 0 (a fraction of the crop side)");
  MSHAPE_CHECK(robust_scale > 0, "robust_scale must be > 0");
  MSHAPE_CHECK(robust_start >= 0, "robust_start must be >= 0 (<= robust_scale: no annealing)");
  MSHAPE_CHECK(anneal_fraction > 0 && anneal_fraction <= 1, "anneal_fraction must be in (0, 1]");
  MSHAPE_CHECK(silhouette_weight >= 0, "silhouette_weight must be >= 0 (0: no silhouette term)");
  MSHAPE_CHECK(silhouette_std > 0, "silhouette_std must be > 0");
  MSHAPE_CHECK(silhouette_points >= 1, "silhouette_points must be >= 1");
  MSHAPE_CHECK(silhouette_vertices >= 1, "silhouette_vertices must be >= 1");
  MSHAPE_CHECK(orient_std > 0 && camera_std > 0, "orient_std and camera_std must be > 0");
  MSHAPE_CHECK(shape_prior_weight > 0 && std::isfinite(shape_prior_weight),
               "shape_prior_weight must be > 0, got ", shape_prior_weight);
  MSHAPE_CHECK(prior_max_pose_std > 0 && prior_max_shape_std > 0,
               "prior_max_pose_std and prior_max_shape_std must be > 0");
  MSHAPE_CHECK(laplace_temperature >= 1 && std::isfinite(laplace_temperature),
               "laplace_temperature must be >= 1 (1: the plain curvature), got ",
               laplace_temperature);
  MSHAPE_CHECK(min_joints >= 1 && min_joints <= 17, "min_joints must be in [1, 17], got ",
               min_joints);
  MSHAPE_CHECK(min_joint_weight >= 0, "min_joint_weight must be >= 0");
  MSHAPE_CHECK(noise_reference >= 0 && std::isfinite(noise_reference),
               "noise_reference must be >= 0 (0: off; a joint RMSE, fraction of the crop side), got ",
               noise_reference);
}

const char* status_name(RefineStatus s) {
  switch (s) {
    case RefineStatus::kRefined: return "refined";
    case RefineStatus::kTooFewJoints: return "too_few_joints";
    case RefineStatus::kInvalidPrior: return "invalid_prior";
    case RefineStatus::kNoImprovement: return "no_improvement";
  }
  return "?";
}

Target target_from_proxy(const encoding::Proxy& proxy) {
  const int R = proxy.resolution;
  TORCH_CHECK(R > 0 && proxy.data.size() == size_t(18) * R * R,
              "target_from_proxy: malformed proxy");
  Target t;
  t.resolution = R;
  t.joints = proxy.joints;
  for (int k = 0; k < 17; ++k) {
    const float c = proxy.confidence[size_t(k)];
    t.weight[size_t(k)] =
        proxy.visible[size_t(k)] && std::isfinite(c) ? std::clamp(c, 0.f, 1.f) : 0.f;
  }
  t.silhouette.assign(proxy.data.begin(), proxy.data.begin() + int64_t(R) * R);
  return t;
}

Target target_from_tensor(const at::Tensor& proxy) {
  TORCH_CHECK(proxy.dim() == 3 && proxy.size(0) == 18 && proxy.size(1) == proxy.size(2) &&
                  proxy.scalar_type() == torch::kFloat32 && proxy.device().is_cpu(),
              "target_from_tensor: proxy must be [18,R,R] float32 on the CPU");
  const auto p = proxy.contiguous();
  const int R = int(p.size(1));
  const float* d = p.data_ptr<float>();
  Target t;
  t.resolution = R;
  t.silhouette.assign(d, d + int64_t(R) * R);
  for (int k = 0; k < 17; ++k) {
    const float* h = d + int64_t(k + 1) * R * R;
    int best = 0;
    for (int i = 1; i < R * R; ++i)
      if (h[i] > h[best]) best = i;
    if (!(h[best] > 0)) continue;  // dropped joint: all-zero heatmap
    const int r = best / R, c = best % R;
    // Parabolic sub-pixel peak along each axis (the heatmap is a sampled
    // Gaussian, whose log is a parabola: fit it through the three samples).
    auto offset = [&](int i0, int step, int pos) {
      if (pos <= 0 || pos >= R - 1) return 0.0;
      const double a = h[i0 - step], b = h[i0], cc = h[i0 + step];
      if (!(a > 0 && cc > 0)) return 0.0;
      const double la = std::log(a), lb = std::log(b), lc = std::log(cc);
      const double den = la - 2 * lb + lc;
      return den < 0 ? std::clamp(0.5 * (la - lc) / den, -0.5, 0.5) : 0.0;
    };
    t.joints[size_t(2 * k)] = float(c + 0.5 + offset(best, 1, c));
    t.joints[size_t(2 * k + 1)] = float(r + 0.5 + offset(best, R, r));
    t.weight[size_t(k)] = 1.f;
  }
  return t;
}

namespace {

// ρ as a function of the squared scaled residual s = e²: s / (1 + s/τ²).
torch::Tensor robust(const torch::Tensor& s, double tau) { return s / (1 + s / (tau * tau)); }
// dρ/ds, the Gauss–Newton weight of a residual.
torch::Tensor robust_weight(const torch::Tensor& s, double tau) {
  return (1 + s / (tau * tau)).pow(-2);
}

// Pixels of the mask (> 0.5) with a 4-neighbour outside it, not on the crop's
// edge (a mask cut by the crop is truncation, not the person's outline),
// raster order, every k-th so that at most `count` remain. Pixel centres.
std::vector<float> boundary_points(const std::vector<float>& sil, int R, int count) {
  std::vector<float> pts;
  auto in = [&](int r, int c) { return sil[size_t(r) * R + c] > 0.5f; };
  for (int r = 1; r < R - 1; ++r)
    for (int c = 1; c < R - 1; ++c)
      if (in(r, c) && (!in(r - 1, c) || !in(r + 1, c) || !in(r, c - 1) || !in(r, c + 1))) {
        pts.push_back(float(c + 0.5));
        pts.push_back(float(r + 0.5));
      }
  const int64_t n = int64_t(pts.size() / 2);
  if (n <= count) return pts;
  std::vector<float> out;
  for (int64_t i = 0; i < count; ++i) {
    const int64_t j = i * n / count;
    out.push_back(pts[size_t(2 * j)]);
    out.push_back(pts[size_t(2 * j + 1)]);
  }
  return out;
}

// Distance (pixels) of every pixel to the nearest mask pixel; 0 inside.
std::vector<float> outside_distance(const std::vector<float>& sil, int R) {
  cv::Mat outside(R, R, CV_8UC1);
  for (int i = 0; i < R * R; ++i) outside.data[i] = sil[size_t(i)] > 0.5f ? 0 : 255;
  cv::Mat dt;
  cv::distanceTransform(outside, dt, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  std::vector<float> out(size_t(R) * R);
  for (int r = 0; r < R; ++r)
    for (int c = 0; c < R; ++c) out[size_t(r) * R + c] = dt.at<float>(r, c);
  return out;
}

bool finite_positive(const at::Tensor& v) {
  return torch::isfinite(v).all().item<bool>() && (v > 0).all().item<bool>();
}

// Every field detached, on the CPU in float32, in tensors of its own.
model::Distributions cpu_copy(const model::Distributions& d) {
  auto cpu = [](const at::Tensor& t) { return t.detach().to(torch::kCPU, torch::kFloat).clone(); };
  model::Distributions c;
  c.shape_mean = cpu(d.shape_mean);
  c.shape_var = cpu(d.shape_var);
  c.pose_mean = cpu(d.pose_mean);
  c.pose_var = cpu(d.pose_var);
  c.global_orient = cpu(d.global_orient);
  c.cam = cpu(d.cam);
  return c;
}

// Row i of every field of `src` into `dst` (both CPU float32).
void copy_row(model::Distributions& dst, int64_t i, const model::Distributions& src) {
  dst.shape_mean[i].copy_(src.shape_mean[i]);
  dst.shape_var[i].copy_(src.shape_var[i]);
  dst.pose_mean[i].copy_(src.pose_mean[i]);
  dst.pose_var[i].copy_(src.pose_var[i]);
  dst.global_orient[i].copy_(src.global_orient[i]);
  dst.cam[i].copy_(src.cam[i]);
}

// What one fit of a set of images leaves besides their reports.
struct FitOutcome {
  int steps = 0;             // Adam steps run
  std::vector<double> rmse;  // per active image: joint RMSE at its group's best iterate,
                             // accepted or not (crop-side fractions)
  std::vector<char> failed;  // per active image: its group met a non-finite value
};

// Steps 2 to 5 of refine_group for the images `active` (each with a valid
// prior and enough joints), whose data terms are weighted by `weight`
// (one per active image: 1, or 1/T_i of a tempered fit). The fit starts from
// the network's answer `net` (CPU float32, [N,...]) and writes each active
// image's report and its rows of res.refined (the refined answer, or `net`'s
// where its group's fit is not accepted).
FitOutcome fit_images(body::BodyModelImpl& body, const model::Distributions& net,
                      const std::vector<Target>& targets, const std::vector<int64_t>& group_of,
                      const std::vector<int64_t>& active, const std::vector<float>& weight,
                      const RefineOptions& opt, model::ShapeCombination shape_combination,
                      double shape_prior_var, RefineResult& res) {
  const int64_t NB = body.num_betas();
  // 2. The active images' data on the body's device and dtype.
  const auto dev = body.device();
  const auto dt = body.dtype();
  const auto fo = torch::TensorOptions().dtype(dt).device(dev);
  const int64_t A = int64_t(active.size());
  const auto aidx = torch::tensor(active, torch::kInt64);
  auto take = [&](const at::Tensor& t) { return t.index_select(0, aidx).to(dev, dt); };
  const auto mu_pose = take(net.pose_mean);
  const auto sd_pose = take(net.pose_var).sqrt().clamp_max(opt.prior_max_pose_std);
  const auto orient0 = take(net.global_orient);
  const auto cam0 = take(net.cam);
  // Groups of active images, renumbered 0..G-1 in first-seen order.
  std::map<int64_t, int64_t> gid;
  std::vector<int64_t> g_of(static_cast<size_t>(A));
  for (int64_t a = 0; a < A; ++a) {
    const int64_t g = group_of[size_t(active[size_t(a)])];
    const auto it = gid.find(g);
    g_of[size_t(a)] = it == gid.end() ? (gid[g] = int64_t(gid.size())) : it->second;
  }
  const int64_t G = int64_t(gid.size());
  const auto gidx = torch::tensor(g_of, torch::kInt64).to(dev);
  // β prior per group: its images' Gaussians fused by `shape_combination`
  // (model/combine.h; by default the paper's product, Eqn. 4), the same
  // fusion as the demo's network answer.
  const auto means_a = take(net.shape_mean), vars_a = take(net.shape_var);
  // Members listed once from g_of (not a mask over all images per group:
  // eval refines thousands of one-image groups).
  std::vector<std::vector<int64_t>> members(static_cast<size_t>(G));
  for (int64_t a = 0; a < A; ++a) members[size_t(g_of[size_t(a)])].push_back(a);
  auto mu_g = torch::empty({G, NB}, fo), var_g = torch::empty({G, NB}, fo);
  for (int64_t g = 0; g < G; ++g) {
    const auto rows = torch::tensor(members[size_t(g)], torch::kInt64).to(dev);
    const auto f = model::combine_shapes(shape_combination, means_a.index_select(0, rows),
                                         vars_a.index_select(0, rows), shape_prior_var);
    mu_g[g].copy_(f.mean);
    var_g[g].copy_(f.var);
  }
  const auto prec_g = var_g.reciprocal();
  const auto sd_g =
      (prec_g.rsqrt() / std::sqrt(opt.shape_prior_weight)).clamp_max(opt.prior_max_shape_std);
  const auto group_size = torch::zeros({G}, fo).index_add_(0, gidx, torch::ones({A}, fo));

  // Targets: joints [A,17,2] as crop-side fractions, weights [A,17].
  std::vector<float> jt(size_t(A) * 34), jw(size_t(A) * 17);
  std::vector<int64_t> res_of(static_cast<size_t>(A));
  for (int64_t a = 0; a < A; ++a) {
    const auto& t = targets[size_t(active[size_t(a)])];
    res_of[size_t(a)] = t.resolution;
    for (int k = 0; k < 17; ++k) {
      const float w = t.weight[size_t(k)];
      const float u = t.joints[size_t(2 * k)], v = t.joints[size_t(2 * k + 1)];
      const bool use = std::isfinite(w) && w >= opt.min_joint_weight && std::isfinite(u) &&
                       std::isfinite(v);
      jw[size_t(17 * a + k)] = use ? w : 0.f;
      jt[size_t(34 * a + 2 * k)] = use ? u / float(t.resolution) : 0.f;
      jt[size_t(34 * a + 2 * k + 1)] = use ? v / float(t.resolution) : 0.f;
    }
  }
  const auto joints_t = torch::from_blob(jt.data(), {A, 17, 2}, torch::kFloat).to(dev, dt).clone();
  const auto joints_w = torch::from_blob(jw.data(), {A, 17}, torch::kFloat).to(dev, dt).clone();
  // Silhouette: distance maps [A,1,R,R] (crop-side fractions) and boundary
  // points [A,P,2] (fractions, padded; mask [A,P]). Images of another
  // resolution than the first active one, or without a mask, get none.
  const bool use_sil = opt.silhouette_weight > 0;
  const int R = int(res_of[0]);
  const int P = opt.silhouette_points;
  torch::Tensor dist_maps, bpts, bmask, has_sil;
  if (use_sil) {
    std::vector<float> dm(size_t(A) * R * R, 0.f), bp(size_t(A) * P * 2, 0.f), bm(size_t(A) * P, 0.f),
        hs(size_t(A), 0.f);
    for (int64_t a = 0; a < A; ++a) {
      const auto& t = targets[size_t(active[size_t(a)])];
      if (t.resolution != R || t.silhouette.empty()) continue;
      const auto pts = boundary_points(t.silhouette, R, P);
      if (pts.empty()) continue;
      const auto d = outside_distance(t.silhouette, R);
      for (size_t i = 0; i < d.size(); ++i) dm[size_t(a) * R * R + i] = d[i] / float(R);
      for (size_t i = 0; i < pts.size(); ++i) bp[size_t(a) * P * 2 + i] = pts[i] / float(R);
      for (size_t i = 0; i < pts.size() / 2; ++i) bm[size_t(a) * P + i] = 1.f;
      hs[size_t(a)] = 1.f;
    }
    dist_maps = torch::from_blob(dm.data(), {A, 1, R, R}, torch::kFloat).to(dev, dt).clone();
    bpts = torch::from_blob(bp.data(), {A, P, 2}, torch::kFloat).to(dev, dt).clone();
    bmask = torch::from_blob(bm.data(), {A, P}, torch::kFloat).to(dev, dt).clone();
    has_sil = torch::from_blob(hs.data(), {A}, torch::kFloat).to(dev, dt).clone();
  }
  const int64_t V = body.num_vertices();
  const int64_t K = std::min<int64_t>(opt.silhouette_vertices, V);
  const auto sub_v = torch::div(torch::arange(K, torch::kInt64) * V, K, "floor").to(dev);
  const auto cam_from_body = torch::tensor({1.0, -1.0, -1.0}, fo);  // diag(1,−1,−1)
  // Per image: 1/focal (0: weak perspective) [A] and the principal point [A,2].
  torch::Tensor inv_focal, principal;
  {
    std::vector<float> fi(size_t(A), 0.f), pp(size_t(A) * 2, 0.f);
    for (int64_t a = 0; a < A; ++a) {
      const auto& t = targets[size_t(active[size_t(a)])];
      if (!(t.focal > 0)) continue;
      fi[size_t(a)] = float(1.0 / t.focal);
      pp[size_t(a) * 2] = float(t.principal[0]);
      pp[size_t(a) * 2 + 1] = float(t.principal[1]);
    }
    inv_focal = torch::from_blob(fi.data(), {A}, torch::kFloat).to(dev, dt).clone();
    principal = torch::from_blob(pp.data(), {A, 2}, torch::kFloat).to(dev, dt).clone();
  }

  // 3. The parameters (whitened offsets from the network's answer).
  auto z_pose = torch::zeros({A, 69}, fo).requires_grad_(true);
  auto z_beta = torch::zeros({G, NB}, fo).requires_grad_(true);
  auto z_orient = torch::zeros({A, 3}, fo).requires_grad_(true);
  auto z_scale = torch::zeros({A, 1}, fo).requires_grad_(true);
  auto z_trans = torch::zeros({A, 2}, fo).requires_grad_(true);
  // Graduated non-convexity: τ starts at robust_start (a nearly quadratic
  // kernel, so far-off joints pull the body towards them instead of being
  // written off as outliers at the network's answer) and shrinks
  // geometrically to robust_scale over the first anneal_fraction of the steps.
  double tau = opt.robust_scale;  // the final kernel: the start is judged under it
  // Per-image weight of the data terms: 1, or 1/T_i in a tempered second fit.
  const auto data_w =
      torch::from_blob(const_cast<float*>(weight.data()), {A}, torch::kFloat).to(dev, dt).clone();
  const double inv_j2 = 1.0 / (opt.joint_std * opt.joint_std);
  const double inv_s2 = 1.0 / (opt.silhouette_std * opt.silhouette_std);

  struct Eval {
    torch::Tensor energy;       // [A] per image, data + prior
    torch::Tensor joint_sq;     // [A,17] squared joint distances (fractions²)
    torch::Tensor proj;         // [A,17,2] projected joints (fractions)
  };
  torch::Tensor nearest;  // [A,P] the boundary points' nearest subsampled vertices
  constexpr int kSearchEvery = 4;
  int search_step = 0;
  // z_beta_img: [A,NB] per-image copy of the group offsets (or undefined: use z_beta).
  // joints_only: the 2D joint term and the prior through the body's joints-only
  // path (no mesh, no silhouette), for the curvature of step 5.
  auto evaluate = [&](const torch::Tensor& zb_img, bool joints_only = false) {
    const bool sil = use_sil && !joints_only;
    Eval e;
    const auto zb = zb_img.defined() ? zb_img : z_beta.index_select(0, gidx);
    const auto beta = mu_g.index_select(0, gidx) + sd_g.index_select(0, gidx) * zb;
    const auto pose = mu_pose + sd_pose * z_pose;
    const auto orient = orient0 + opt.orient_std * z_orient;
    const auto s = cam0.slice(1, 0, 1) * (opt.camera_std * z_scale).exp();  // [A,1]
    const auto t = cam0.slice(1, 1, 3) + opt.camera_std * z_trans;          // [A,2]
    const auto out = sil ? body.forward(beta, pose, orient) : body.forward_joints(beta, pose, orient);
    TORCH_CHECK(out.coco_joints.defined(), "refine_group: the body model has no COCO joints");
    // Crop-side fractions: (n + 1)/2 with n = s·(flip·xy + t) (demo/fit.h),
    // or with a known camera n = c + (that − c)/(1 + s·z_cam/focal): a pinhole
    // whose depth t_z = focal/s makes both agree at z_cam = 0
    // (geometry::pinhole_from_weak_project). The training renders are pinhole
    // (300 px at 256², a 46° field of view), so for a body ~0.3 m deep at
    // 2.5 m the weak-perspective fit mistakes foreshortening for rotation
    // (docs/refinement.md "A known camera").
    const auto cam_now = torch::cat({s, t}, 1);  // [A,3]
    auto project = [&](const torch::Tensor& p) {  // [A,M,3] body frame -> [A,M,2]
      return (geometry::pinhole_from_weak_project(p * cam_from_body, cam_now, inv_focal,
                                                  principal) +
              1) *
             0.5;
    };
    e.proj = project(out.coco_joints);
    e.joint_sq = (e.proj - joints_t).pow(2).sum(-1);                      // [A,17]
    auto energy = 0.5 * (joints_w * robust(e.joint_sq * inv_j2, tau)).sum(1);
    if (sil) {
      const auto pv = project(out.vertices);                              // [A,V,2]
      // Vertex -> mask: distance map at the projected vertex (grid_sample,
      // align_corners false = the pixel-centre convention of the crop).
      const auto grid = (pv * 2 - 1).unsqueeze(1);                        // [A,1,V,2]
      const auto d = torch::nn::functional::grid_sample(
                         dist_maps, grid,
                         torch::nn::functional::GridSampleFuncOptions()
                             .mode(torch::kBilinear)
                             .padding_mode(torch::kBorder)
                             .align_corners(false))
                         .view({A, V});
      const auto to_mask = robust(d.pow(2) * inv_s2, tau).mean(1);
      // Mask boundary -> nearest (subsampled) vertex. The nearest vertex is
      // found without autograd (the [A,P,K] search would otherwise dominate
      // the step's backward); the distance to it is then differentiable, the
      // same gradient as through a min.
      const auto pk = pv.index_select(1, sub_v);                          // [A,K,2]
      // It moves little between steps: searched again every kSearchEvery steps.
      if (!nearest.defined() || search_step++ % kSearchEvery == 0) {
        torch::NoGradGuard ng;
        const auto pkd = pk.detach();
        // ‖b − p‖² = ‖b‖² + ‖p‖² − 2 b·p: one batched product, no [A,P,K,2] temporary.
        const auto d2all = bpts.pow(2).sum(-1, true) + pkd.pow(2).sum(-1).unsqueeze(1) -
                           2 * torch::bmm(bpts, pkd.transpose(1, 2));
        nearest = d2all.argmin(2);                                        // [A,P]
      }
      const auto pn = pk.gather(1, nearest.unsqueeze(-1).expand({A, P, 2}));  // [A,P,2]
      const auto d2 = (bpts - pn).pow(2).sum(-1);                         // [A,P]
      const auto to_mesh = (robust(d2 * inv_s2, tau) * bmask).sum(1) / bmask.sum(1).clamp_min(1);
      energy = energy + opt.silhouette_weight * 0.5 * has_sil * (to_mask + to_mesh);
    }
    energy = energy * data_w;
    const auto prior_img = 0.5 * (z_pose.pow(2).sum(1) + z_orient.pow(2).sum(1) +
                                  z_scale.pow(2).sum(1) + z_trans.pow(2).sum(1));
    // The group's β prior, shared out over its images for the per-image report.
    const auto prior_beta = 0.5 * z_beta.pow(2).sum(1) / group_size;     // [G]
    e.energy = energy + prior_img + prior_beta.index_select(0, gidx);
    return e;
  };
  auto joint_rmse = [&](const torch::Tensor& sq) {  // [A,17] -> [A]
    return ((joints_w * sq).sum(1) / joints_w.sum(1).clamp_min(1e-12)).sqrt();
  };

  // 4. The loop: one fit from the network's answer. Every group keeps its
  // own best iterate and its own stopping test, and a finished group is held
  // at its best while the others go on: the groups share no parameter and
  // Adam is elementwise, so a group's answer does not depend on which other
  // groups share its batch (up to rounding).
  std::vector<torch::Tensor> params = {z_pose, z_beta, z_orient, z_scale, z_trans};
  // z_beta has a row per group; the others a row per image.
  constexpr size_t kBetaParam = 1;
  auto rows_of = [&](size_t i, const torch::Tensor& mask_g) {
    return (i == kBetaParam ? mask_g : mask_g.index_select(0, gidx)).unsqueeze(1);
  };
  auto per_group = [&](const torch::Tensor& e_img) {  // [A] -> G doubles
    const auto eg = torch::zeros({G}, fo).index_add_(0, gidx, e_img.detach())
                        .to(torch::kCPU, torch::kDouble).contiguous();
    return std::vector<double>(eg.data_ptr<double>(), eg.data_ptr<double>() + G);
  };
  auto group_mask = [&](const std::vector<char>& flag) {  // G flags -> [G] bool on dev
    std::vector<uint8_t> f(flag.begin(), flag.end());
    return torch::from_blob(f.data(), {G}, torch::kUInt8).to(torch::kBool).to(dev).clone();
  };
  torch::Tensor e0_img, rmse0;
  {
    torch::NoGradGuard ng;
    tau = opt.robust_scale;  // the start is judged under the final kernel
    const auto e = evaluate({});
    e0_img = e.energy.detach().clone();
    rmse0 = joint_rmse(e.joint_sq).detach().clone();
  }
  const auto e0_g = per_group(e0_img);
  tau = std::max(opt.robust_start, opt.robust_scale);
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> best(static_cast<size_t>(G), inf);
  if (tau == opt.robust_scale) best = e0_g;
  std::vector<torch::Tensor> best_params;
  for (const auto& p : params) best_params.push_back(p.detach().clone());
  std::vector<std::vector<double>> history(static_cast<size_t>(G));
  std::vector<char> done(static_cast<size_t>(G), 0), failed(static_cast<size_t>(G), 0);
  torch::optim::Adam adam(params, torch::optim::AdamOptions(opt.lr));
  int steps = 0;
  for (int k = 0; k < opt.steps; ++k) {
    const double lr = opt.lr * std::pow(opt.final_lr_factor, double(k) / std::max(1, opt.steps));
    const double anneal_steps = std::max(1.0, opt.anneal_fraction * opt.steps);
    const double tau_k =
        opt.robust_start > opt.robust_scale
            ? opt.robust_start * std::pow(opt.robust_scale / opt.robust_start,
                                          std::min(1.0, double(k) / anneal_steps))
            : opt.robust_scale;
    if (tau_k != tau) {
      // The objective changes with τ: the best iterate is judged anew under
      // the kernel from here on; at the end each group's answer is compared
      // with its start under the final τ (step 5).
      tau = tau_k;
      for (int64_t g = 0; g < G; ++g)
        if (!done[size_t(g)]) {
          best[size_t(g)] = inf;
          history[size_t(g)].clear();
        }
    }
    static_cast<torch::optim::AdamOptions&>(adam.param_groups()[0].options()).lr(lr);
    adam.zero_grad();
    const auto e = evaluate({});
    const auto eg = per_group(e.energy);
    std::vector<char> better(static_cast<size_t>(G), 0);
    bool failed_now = false;  // a group met a non-finite value at this step
    for (int64_t g = 0; g < G; ++g) {
      const size_t gi = size_t(g);
      if (done[gi]) continue;
      const double v = eg[gi];
      if (!std::isfinite(v)) {  // that group stops at its best iterate so far
        failed[gi] = done[gi] = 1;
        failed_now = true;
        continue;
      }
      if (v < best[gi]) {
        best[gi] = v;
        better[gi] = 1;
      }
      auto& h = history[gi];
      h.push_back(v);
      if (h.size() > 10 && h[h.size() - 11] - v < opt.tolerance * std::abs(v)) done[gi] = 1;
    }
    {
      torch::NoGradGuard ng;
      const auto b = group_mask(better);
      for (size_t i = 0; i < params.size(); ++i)
        best_params[i] = torch::where(rows_of(i, b), params[i].detach(), best_params[i]);
    }
    if (std::all_of(done.begin(), done.end(), [](char d) { return d != 0; })) break;
    // Only the running groups' energies are differentiated; a finished one is
    // reset to its best after the update anyway.
    const auto live = group_mask(done).logical_not().index_select(0, gidx);
    torch::where(live, e.energy, torch::zeros_like(e.energy)).sum().backward();
    {
      torch::NoGradGuard ng;
      // A non-finite gradient stops its group (at its best iterate so far).
      auto bad_g = torch::zeros({G}, fo);
      for (size_t i = 0; i < params.size(); ++i) {
        const auto bad = torch::isfinite(params[i].grad()).all(1).logical_not().to(dt);
        bad_g += i == kBetaParam ? bad : torch::zeros({G}, fo).index_add_(0, gidx, bad);
      }
      const auto bg = (bad_g > 0).to(torch::kCPU).contiguous();
      const bool* bad = bg.data_ptr<bool>();
      for (int64_t g = 0; g < G; ++g)
        if (!done[size_t(g)] && bad[g]) {
          failed[size_t(g)] = done[size_t(g)] = 1;
          failed_now = true;
        }
      // A group failed at this step may have a non-finite gradient: zeroed so
      // that Adam's state stays finite (its rows are reset to their best below).
      if (failed_now)
        for (auto& p : params) p.grad().nan_to_num_(0, 0, 0);
    }
    adam.step();
    ++steps;
    if (std::any_of(done.begin(), done.end(), [](char d) { return d != 0; })) {
      torch::NoGradGuard ng;
      const auto d = group_mask(done);
      for (size_t i = 0; i < params.size(); ++i)
        params[i].copy_(torch::where(rows_of(i, d), best_params[i], params[i]));
    }
  }
  // Every group's lowest objective seen (the last step's update is never
  // evaluated, so it is not trusted).
  {
    torch::NoGradGuard ng;
    for (size_t i = 0; i < params.size(); ++i) params[i].copy_(best_params[i]);
  }
  const int64_t n_failed = std::count(failed.begin(), failed.end(), char(1));
  if (n_failed > 0)
    spdlog::warn("refinement: {} of {} group(s) met a non-finite value and keep the network's "
                 "answer",
                 n_failed, G);
  tau = opt.robust_scale;  // step 5 judges and linearises under the final kernel

  // 5. Per-group acceptance and the Laplace posterior at the optimum.
  torch::Tensor e1_img, rmse1, post_pose_var, post_beta_var;
  {
    torch::NoGradGuard ng;
    const auto e = evaluate({});
    e1_img = e.energy.clone();
    rmse1 = joint_rmse(e.joint_sq);
  }
  {
    // Per-image copies of the β offsets, so the curvature of each image's
    // joints in β is its own; the joints-only path, so that the 34 backward
    // passes below skin only the joints' vertices, not the whole mesh.
    const auto zb_img = z_beta.detach().index_select(0, gidx).clone().requires_grad_(true);
    const auto e = evaluate(zb_img, /*joints_only=*/true);
    // Gauss–Newton residuals of the joint term: r = sqrt(c·ρ'(s))·(π(J) − j)/σ,
    // so that ½ Σ c ρ(s) ≈ ½ ‖r‖² to second order at the optimum.
    const auto gn_w = (joints_w * robust_weight(e.joint_sq.detach() * inv_j2, tau)).sqrt();
    const auto r = ((e.proj - joints_t) * std::sqrt(inv_j2) *
                    (gn_w * data_w.sqrt().unsqueeze(1)).unsqueeze(-1))
                       .view({A, 34});
    auto h_pose = torch::zeros({A, 69}, fo), h_beta = torch::zeros({A, NB}, fo);
    for (int m = 0; m < 34; ++m) {
      const auto g = torch::autograd::grad({r.select(1, m).sum()}, {z_pose, zb_img}, {},
                                           /*retain_graph=*/m + 1 < 34, false, true);
      if (g[0].defined()) h_pose += g[0].pow(2);
      if (g[1].defined()) h_beta += g[1].pow(2);
    }
    const double inv_t = 1.0 / opt.laplace_temperature;
    post_pose_var = sd_pose.pow(2) / (1 + inv_t * h_pose);
    // β's curvature summed over the group's images. The reported spread uses
    // the network's own prior (σ_PC), not the w_β-narrowed one: w_β only
    // regularises the point estimate (refine.h), it is no extra evidence.
    const auto h_g = torch::zeros({G, NB}, fo).index_add_(0, gidx, h_beta);
    const auto sd_net = prec_g.rsqrt().clamp_max(opt.prior_max_shape_std);
    post_beta_var = 1.0 / (sd_net.pow(-2) + inv_t * h_g / sd_g.pow(2));
  }
  const auto e1_g = per_group(e1_img);

  torch::NoGradGuard ng;
  const auto beta_g = (mu_g + sd_g * z_beta).to(torch::kCPU, torch::kFloat);
  const auto beta_var_g = post_beta_var.to(torch::kCPU, torch::kFloat);
  const auto pose = (mu_pose + sd_pose * z_pose).to(torch::kCPU, torch::kFloat);
  const auto pose_var = post_pose_var.to(torch::kCPU, torch::kFloat);
  const auto orient = (orient0 + opt.orient_std * z_orient).to(torch::kCPU, torch::kFloat);
  const auto s = (cam0.slice(1, 0, 1) * (opt.camera_std * z_scale).exp()).to(torch::kCPU, torch::kFloat);
  const auto t = (cam0.slice(1, 1, 3) + opt.camera_std * z_trans).to(torch::kCPU, torch::kFloat);
  const auto e0c = e0_img.to(torch::kCPU, torch::kDouble), e1c = e1_img.to(torch::kCPU, torch::kDouble);
  const auto r0c = rmse0.to(torch::kCPU, torch::kDouble), r1c = rmse1.to(torch::kCPU, torch::kDouble);
  FitOutcome out;
  out.steps = steps;
  for (int64_t a = 0; a < A; ++a) {
    const int64_t i = active[size_t(a)], g = g_of[size_t(a)];
    out.rmse.push_back(r1c[a].item<double>());
    out.failed.push_back(failed[size_t(g)]);
    auto& rep = res.images[size_t(i)];
    rep.energy_before = e0c[a].item<double>();
    rep.joint_rmse_before = r0c[a].item<double>();
    const double after = e1_g[size_t(g)];
    if (failed[size_t(g)] || !std::isfinite(after) || !(after < e0_g[size_t(g)])) {
      rep.status = RefineStatus::kNoImprovement;
      rep.reason = failed[size_t(g)]
                       ? "a non-finite value during the fit; the network's answer is kept"
                       : "the fit did not lower the objective; the network's answer is kept";
      rep.energy_after = rep.energy_before;
      rep.joint_rmse_after = rep.joint_rmse_before;
      copy_row(res.refined, i, net);  // an earlier fit of this image may have written here
      continue;
    }
    rep.status = RefineStatus::kRefined;
    rep.reason.clear();
    rep.energy_after = e1c[a].item<double>();
    rep.joint_rmse_after = r1c[a].item<double>();
    res.refined.pose_mean[i].copy_(pose[a]);
    res.refined.pose_var[i].copy_(pose_var[a]);
    res.refined.shape_mean[i].copy_(beta_g[g]);
    res.refined.shape_var[i].copy_(beta_var_g[g]);
    res.refined.global_orient[i].copy_(orient[a]);
    res.refined.cam[i][0] = s[a][0];
    res.refined.cam[i].slice(0, 1, 3).copy_(t[a]);
  }
  return out;
}

}  // namespace

RefineResult refine_group(body::BodyModelImpl& body, const model::Distributions& prior,
                          const std::vector<Target>& targets, const std::vector<int64_t>& group_of,
                          const RefineOptions& opt, model::ShapeCombination shape_combination,
                          double shape_prior_var) {
  opt.check();
  TORCH_CHECK(shape_combination != model::ShapeCombination::kPcPrior ||
                  (shape_prior_var > 0 && std::isfinite(shape_prior_var)),
              "refine_group: shape combination pc_prior needs the network's training prior "
              "variance (> 0), got ",
              shape_prior_var);
  // The fit needs autograd even where the caller runs under a NoGradGuard.
  torch::AutoGradMode grad_mode(true);
  const Timer timer;
  const int64_t N = prior.size();
  const int64_t NB = body.num_betas();
  TORCH_CHECK(N >= 1, "refine_group: no image");
  TORCH_CHECK(int64_t(targets.size()) == N && int64_t(group_of.size()) == N,
              "refine_group: ", N, " prior rows but ", targets.size(), " targets and ",
              group_of.size(), " group indices");
  for (int64_t i = 0; i < N; ++i) {
    const auto& t = targets[size_t(i)];
    TORCH_CHECK(std::isfinite(t.focal) && t.focal >= 0 && std::isfinite(t.principal[0]) &&
                    std::isfinite(t.principal[1]),
                "refine_group: target ", i, " has focal ", t.focal, " and principal point (",
                t.principal[0], ", ", t.principal[1], "); expected focal >= 0 (0: weak "
                "perspective) and a finite principal point");
  }
  TORCH_CHECK(prior.shape_mean.sizes() == at::IntArrayRef({N, NB}) &&
                  prior.shape_var.sizes() == at::IntArrayRef({N, NB}),
              "refine_group: shape_mean/shape_var must be [N,", NB, "]");
  TORCH_CHECK(prior.pose_mean.sizes() == at::IntArrayRef({N, 69}) &&
                  prior.pose_var.sizes() == at::IntArrayRef({N, 69}),
              "refine_group: pose_mean/pose_var must be [N,69]");
  TORCH_CHECK(prior.global_orient.sizes() == at::IntArrayRef({N, 3}) &&
                  prior.cam.sizes() == at::IntArrayRef({N, 3}),
              "refine_group: global_orient and cam must be [N,3]");

  // The answer starts as the network's; images that are refined overwrite it.
  const model::Distributions net = cpu_copy(prior);
  RefineResult res;
  res.refined = cpu_copy(net);
  res.images.resize(size_t(N));

  // 1. Which images take part.
  std::vector<int64_t> active;
  for (int64_t i = 0; i < N; ++i) {
    auto& rep = res.images[size_t(i)];
    const auto& t = targets[size_t(i)];
    TORCH_CHECK(t.resolution > 0, "refine_group: target ", i, " has no resolution");
    TORCH_CHECK(t.silhouette.empty() || t.silhouette.size() == size_t(t.resolution) * t.resolution,
                "refine_group: target ", i, " silhouette is not R x R");
    for (int k = 0; k < 17; ++k) {
      const float w = t.weight[size_t(k)];
      const float u = t.joints[size_t(2 * k)], v = t.joints[size_t(2 * k + 1)];
      rep.joints_used += std::isfinite(w) && w >= opt.min_joint_weight && std::isfinite(u) &&
                         std::isfinite(v);
    }
    const bool prior_ok =
        finite_positive(res.refined.pose_var[i]) && finite_positive(res.refined.shape_var[i]) &&
        torch::isfinite(res.refined.pose_mean[i]).all().item<bool>() &&
        torch::isfinite(res.refined.shape_mean[i]).all().item<bool>() &&
        torch::isfinite(res.refined.global_orient[i]).all().item<bool>() &&
        torch::isfinite(res.refined.cam[i]).all().item<bool>() &&
        res.refined.cam[i][0].item<float>() > 0;
    if (!prior_ok) {
      rep.status = RefineStatus::kInvalidPrior;
      rep.reason = "the network's distribution has a non-finite or non-positive value";
    } else if (rep.joints_used < opt.min_joints) {
      rep.status = RefineStatus::kTooFewJoints;
      rep.reason = str_cat(rep.joints_used, " usable joint(s), refinement needs ", opt.min_joints);
    } else {
      active.push_back(i);
    }
  }
  if (active.empty() || opt.steps == 0) {
    res.seconds = timer.seconds();
    return res;
  }

  // 2-5. The fit of every active image.
  const auto first = fit_images(body, net, targets, group_of, active,
                                std::vector<float>(active.size(), 1.f), opt, shape_combination,
                                shape_prior_var, res);
  res.steps = first.steps;
  if (opt.noise_reference > 0) {
    // Noisy evidence: a residual the fit could not remove is read as noise
    // the likelihood's σ did not allow for (an occluder, a misplaced joint),
    // and that image's data terms are tempered by T_i in a second fit from
    // the network's answer (refine.h). T_i comes from the first fit's best
    // iterate, accepted or not. Only groups with a tempered image are fitted
    // again, all their images together (they share β); the others keep their
    // first fit, which is what a second fit at T = 1 would retrace. A group
    // that met a non-finite value is not fitted again.
    struct Again {
      bool finite = true, tempered = false;
    };
    std::map<int64_t, Again> again_g;  // per group
    std::vector<double> temp(active.size(), 1.0);
    for (size_t a = 0; a < active.size(); ++a) {
      const double q = first.rmse[a] / opt.noise_reference;
      temp[a] = std::max(1.0, q * q);
      auto& f = again_g[group_of[size_t(active[a])]];
      f.finite = f.finite && !first.failed[a];
      f.tempered = f.tempered || temp[a] > 1;
    }
    std::vector<int64_t> again;
    std::vector<float> weight;
    std::vector<double> again_temp;
    for (size_t a = 0; a < active.size(); ++a) {
      const auto& f = again_g[group_of[size_t(active[a])]];
      if (!f.finite || !f.tempered) continue;
      again.push_back(active[a]);
      weight.push_back(float(1.0 / temp[a]));
      again_temp.push_back(temp[a]);
    }
    if (!again.empty()) {
      res.steps += fit_images(body, net, targets, group_of, again, weight, opt, shape_combination,
                              shape_prior_var, res)
                       .steps;
      for (size_t j = 0; j < again.size(); ++j)
        res.images[size_t(again[j])].temperature = again_temp[j];
    }
  }
  res.seconds = timer.seconds();
  return res;
}

}  // namespace mshape::refine
