#include "body/lbs.h"

#include <ATen/Parallel.h>
#include "core/torch_api.h"
#include <torch/autograd.h>

#include "body/skin_grad.h"
#include "body/skin_kernel.h"
#include "geometry/rotation.h"

namespace mshape::body {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// ---------------------------------------------------------------------------
// Kinematic chain. The chain is 23 dependent 3x4 products per body: as torch
// ops that is ~100 tiny kernels (plus as many in backward) whose dispatch cost
// dominates at SMPL size, so on the CPU it runs as one hand-written loop with a
// hand-written reverse pass.

template <class T>
inline void mat3_mul(const T* a, const T* b, T* c) {  // c = a·b
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      c[i * 3 + j] = a[i * 3] * b[j] + a[i * 3 + 1] * b[3 + j] + a[i * 3 + 2] * b[6 + j];
}

template <class T>
void chain_forward_kernel(const T* rot, const T* joints, const int64_t* parents, int64_t batch,
                          int64_t nj, T* rg_out, T* tg_out, T* a_out) {
  at::parallel_for(0, batch, 8, [&](int64_t b0, int64_t b1) {
    for (int64_t b = b0; b < b1; ++b) {
      const T* r = rot + b * nj * 9;
      const T* jt = joints + b * nj * 3;
      T* rg = rg_out + b * nj * 9;
      T* tg = tg_out + b * nj * 3;
      T* a = a_out + b * nj * 12;
      for (int64_t i = 0; i < nj; ++i) {
        const int64_t p = parents[i];
        T* rgi = rg + i * 9;
        T* tgi = tg + i * 3;
        const T* ji = jt + i * 3;
        if (p < 0) {
          for (int k = 0; k < 9; ++k) rgi[k] = r[i * 9 + k];
          for (int k = 0; k < 3; ++k) tgi[k] = ji[k];
        } else {
          const T* rp = rg + p * 9;
          const T* tp = tg + p * 3;
          const T* jp = jt + p * 3;
          mat3_mul(rp, r + i * 9, rgi);
          const T l[3] = {ji[0] - jp[0], ji[1] - jp[1], ji[2] - jp[2]};
          for (int k = 0; k < 3; ++k)
            tgi[k] = rp[k * 3] * l[0] + rp[k * 3 + 1] * l[1] + rp[k * 3 + 2] * l[2] + tp[k];
        }
        // A_i = [Rg_i | tg_i − Rg_i·J_i]
        T* ai = a + i * 12;
        for (int k = 0; k < 3; ++k) {
          ai[k * 4] = rgi[k * 3];
          ai[k * 4 + 1] = rgi[k * 3 + 1];
          ai[k * 4 + 2] = rgi[k * 3 + 2];
          ai[k * 4 + 3] =
              tgi[k] - (rgi[k * 3] * ji[0] + rgi[k * 3 + 1] * ji[1] + rgi[k * 3 + 2] * ji[2]);
        }
      }
    }
  });
}

// Reverse pass of chain_forward_kernel. ga [B,J,12] and gp [B,J,3] are the
// incoming gradients of A and the posed joints (either may be null = zero).
template <class T>
void chain_backward_kernel(const T* rot, const T* joints, const T* rg_all, const int64_t* parents,
                           int64_t batch, int64_t nj, const T* ga, const T* gp, T* grot,
                           T* gjoints) {
  at::parallel_for(0, batch, 8, [&](int64_t b0, int64_t b1) {
    std::vector<T> grg(nj * 9), gtg(nj * 3);
    for (int64_t b = b0; b < b1; ++b) {
      const T* r = rot + b * nj * 9;
      const T* jt = joints + b * nj * 3;
      const T* rg = rg_all + b * nj * 9;
      T* gr = grot + b * nj * 9;
      T* gj = gjoints + b * nj * 3;
      // Seed with the direct gradients: a_i = tg_i − Rg_i J_i, posed_i = tg_i.
      for (int64_t i = 0; i < nj; ++i) {
        const T* gai = ga ? ga + (b * nj + i) * 12 : nullptr;
        const T* gpi = gp ? gp + (b * nj + i) * 3 : nullptr;
        const T* ji = jt + i * 3;
        const T* rgi = rg + i * 9;
        T ta[3] = {0, 0, 0};
        for (int k = 0; k < 3; ++k) {
          if (gai) ta[k] = gai[k * 4 + 3];
          gtg[i * 3 + k] = ta[k] + (gpi ? gpi[k] : T(0));
          for (int m = 0; m < 3; ++m)
            grg[i * 9 + k * 3 + m] = (gai ? gai[k * 4 + m] : T(0)) - ta[k] * ji[m];
        }
        for (int m = 0; m < 3; ++m)
          gj[i * 3 + m] = -(rgi[m] * ta[0] + rgi[3 + m] * ta[1] + rgi[6 + m] * ta[2]);
      }
      for (int64_t i = nj - 1; i >= 1; --i) {
        const int64_t p = parents[i];
        const T* rp = rg + p * 9;
        const T* ri = r + i * 9;
        const T* gri = grg.data() + i * 9;
        const T* gti = gtg.data() + i * 3;
        T* grp = grg.data() + p * 9;
        const T l[3] = {jt[i * 3] - jt[p * 3], jt[i * 3 + 1] - jt[p * 3 + 1],
                        jt[i * 3 + 2] - jt[p * 3 + 2]};
        // Rg_i = Rp·R_i: dR_i = Rpᵀ·dRg_i, dRp += dRg_i·R_iᵀ.
        for (int k = 0; k < 3; ++k)
          for (int m = 0; m < 3; ++m) {
            gr[i * 9 + k * 3 + m] =
                rp[k] * gri[m] + rp[3 + k] * gri[3 + m] + rp[6 + k] * gri[6 + m];
            grp[k * 3 + m] += gri[k * 3] * ri[m * 3] + gri[k * 3 + 1] * ri[m * 3 + 1] +
                              gri[k * 3 + 2] * ri[m * 3 + 2] + gti[k] * l[m];
          }
        // tg_i = Rp·l + tp: dtp += dtg_i, dl = Rpᵀ·dtg_i (l = J_i − J_p).
        for (int k = 0; k < 3; ++k) {
          gtg[p * 3 + k] += gti[k];
          const T dl = rp[k] * gti[0] + rp[3 + k] * gti[1] + rp[6 + k] * gti[2];
          gj[i * 3 + k] += dl;
          gj[p * 3 + k] -= dl;
        }
      }
      for (int k = 0; k < 9; ++k) gr[k] = grg[k];
      for (int k = 0; k < 3; ++k) gj[k] += gtg[k];
    }
  });
}

struct ChainFunction : public torch::autograd::Function<ChainFunction> {
  static variable_list forward(AutogradContext* ctx, const at::Tensor& rot_in,
                               const at::Tensor& joints_in, std::vector<int64_t> parents) {
    auto rot = rot_in.contiguous();
    auto joints = joints_in.contiguous();
    const int64_t b = rot.size(0), nj = rot.size(1);
    auto rg = torch::empty({b, nj, 3, 3}, rot.options());
    auto tg = torch::empty({b, nj, 3}, rot.options());
    auto a = torch::empty({b, nj, 3, 4}, rot.options());
    AT_DISPATCH_FLOATING_TYPES(rot.scalar_type(), "chain_forward", [&] {
      chain_forward_kernel<scalar_t>(rot.data_ptr<scalar_t>(), joints.data_ptr<scalar_t>(),
                                     parents.data(), b, nj, rg.data_ptr<scalar_t>(),
                                     tg.data_ptr<scalar_t>(), a.data_ptr<scalar_t>());
    });
    ctx->save_for_backward({rot, joints, rg});
    ctx->saved_data["parents"] = parents;
    return {tg, a};
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    auto saved = ctx->get_saved_variables();
    const auto& rot = saved[0];
    const auto& joints = saved[1];
    const auto& rg = saved[2];
    const auto parents = ctx->saved_data["parents"].toIntVector();
    const int64_t b = rot.size(0), nj = rot.size(1);
    auto gp = grads[0].defined() ? grads[0].contiguous() : at::Tensor();
    auto ga = grads[1].defined() ? grads[1].contiguous() : at::Tensor();
    auto grot = torch::empty_like(rot);
    auto gjoints = torch::empty_like(joints);
    AT_DISPATCH_FLOATING_TYPES(rot.scalar_type(), "chain_backward", [&] {
      chain_backward_kernel<scalar_t>(rot.data_ptr<scalar_t>(), joints.data_ptr<scalar_t>(),
                                      rg.data_ptr<scalar_t>(), parents.data(), b, nj,
                                      ga.defined() ? ga.data_ptr<scalar_t>() : nullptr,
                                      gp.defined() ? gp.data_ptr<scalar_t>() : nullptr,
                                      grot.data_ptr<scalar_t>(), gjoints.data_ptr<scalar_t>());
    });
    return {grot, gjoints, at::Tensor()};
  }
};

// Generic chain: one batched product per tree depth (SMPL: 9 levels).
RigidTransforms chain_generic(const at::Tensor& rot, const at::Tensor& joints,
                              const std::vector<int64_t>& parents) {
  const int64_t nj = static_cast<int64_t>(parents.size());
  std::vector<int64_t> depth(nj, 0), pos(nj, 0);
  std::vector<std::vector<int64_t>> levels;
  for (int64_t i = 0; i < nj; ++i) {
    depth[i] = parents[i] < 0 ? 0 : depth[parents[i]] + 1;
    if (static_cast<int64_t>(levels.size()) <= depth[i]) levels.resize(depth[i] + 1);
    pos[i] = static_cast<int64_t>(levels[depth[i]].size());
    levels[depth[i]].push_back(i);
  }
  const auto idx_opts = torch::TensorOptions().dtype(torch::kInt64).device(rot.device());
  auto to_index = [&](const std::vector<int64_t>& v) { return torch::tensor(v, idx_opts); };

  std::vector<at::Tensor> level_r, level_t;
  std::vector<int64_t> order;
  for (size_t d = 0; d < levels.size(); ++d) {
    auto idx = to_index(levels[d]);
    auto r_local = rot.index_select(1, idx);
    auto j_local = joints.index_select(1, idx);
    if (d == 0) {
      level_r.push_back(r_local);
      level_t.push_back(j_local);
    } else {
      std::vector<int64_t> ppos, pj;
      for (int64_t i : levels[d]) {
        ppos.push_back(pos[parents[i]]);
        pj.push_back(parents[i]);
      }
      auto pidx = to_index(ppos);
      auto rp = level_r[d - 1].index_select(1, pidx);
      auto tp = level_t[d - 1].index_select(1, pidx);
      auto l = j_local - joints.index_select(1, to_index(pj));
      level_r.push_back(torch::matmul(rp, r_local));
      level_t.push_back(torch::matmul(rp, l.unsqueeze(-1)).squeeze(-1) + tp);
    }
    order.insert(order.end(), levels[d].begin(), levels[d].end());
  }
  std::vector<int64_t> inverse(nj);
  for (int64_t k = 0; k < nj; ++k) inverse[order[k]] = k;
  auto inv = to_index(inverse);
  auto rg = torch::cat(level_r, 1).index_select(1, inv);
  auto tg = torch::cat(level_t, 1).index_select(1, inv);
  auto ta = tg - torch::matmul(rg, joints.unsqueeze(-1)).squeeze(-1);
  return {tg, torch::cat({rg, ta.unsqueeze(-1)}, -1)};
}

// ---------------------------------------------------------------------------
// Skinning without gradients, fully fused: per vertex, T_v = Σ_j w_vj A_j for
// all bodies at once (an axpy over B·12 contiguous values per non-zero weight,
// so sparse weights such as SMPL's ~4 per vertex cost ~4/24 of dense), then
// applied at once. Unlike the GEMM route it never writes the [V,B,12] T to
// memory. Compiled for AVX-512F, AVX2 and baseline x86-64, chosen at load time;
// float32 on AVX-512F CPUs takes body/skin_kernel.h instead (16 vertices per
// register block: ~4x this loop on dense weights), and on other AVX2+FMA CPUs
// the forward of body/skin_grad.h (8 vertices per register block). This loop
// remains for float64 and CPUs without AVX2.

template <class T>
inline void skin_fused_impl(const T* w, const T* a, const T* vp, int64_t nv, int64_t nj,
                            int64_t batch, T* out) {
  at::parallel_for(0, nv, 64, [&](int64_t v0, int64_t v1) {
    std::vector<T> tbuf(batch * 12);
    T* tv = tbuf.data();
    const int64_t n = batch * 12;
    for (int64_t v = v0; v < v1; ++v) {
      for (int64_t k = 0; k < n; ++k) tv[k] = 0;
      const T* wv = w + v * nj;
      for (int64_t j = 0; j < nj; ++j) {
        const T wj = wv[j];
        if (wj == 0) continue;
        const T* aj = a + j * n;
        for (int64_t k = 0; k < n; ++k) tv[k] += wj * aj[k];
      }
      for (int64_t b = 0; b < batch; ++b) {
        const T* t = tv + b * 12;
        const T* p = vp + (b * nv + v) * 3;
        T* o = out + (b * nv + v) * 3;
        o[0] = t[0] * p[0] + t[1] * p[1] + t[2] * p[2] + t[3];
        o[1] = t[4] * p[0] + t[5] * p[1] + t[6] * p[2] + t[7];
        o[2] = t[8] * p[0] + t[9] * p[1] + t[10] * p[2] + t[11];
      }
    }
  });
}

#if defined(__x86_64__) && defined(__GNUC__)
#define MSHAPE_SIMD_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define MSHAPE_SIMD_CLONES
#endif

MSHAPE_SIMD_CLONES void skin_fused(const float* w, const float* a, const float* vp, int64_t nv,
                                   int64_t nj, int64_t batch, float* out) {
  skin_fused_impl(w, a, vp, nv, nj, batch, out);
}
MSHAPE_SIMD_CLONES void skin_fused(const double* w, const double* a, const double* vp, int64_t nv,
                                   int64_t nj, int64_t batch, double* out) {
  skin_fused_impl(w, a, vp, nv, nj, batch, out);
}

// ---------------------------------------------------------------------------
// Skinning, second half: with T = W·A laid out [V,B,12] (one GEMM), each
// vertex is v' = T_vb[:, :3]·v + T_vb[:, 3]. As torch ops this needs a
// [V,B,3,3] temporary and a reduction; the fused kernel streams T once.

template <class T>
void apply_forward_kernel(const T* tm, const T* vp, int64_t nv, int64_t batch, T* out) {
  at::parallel_for(0, nv, 512, [&](int64_t v0, int64_t v1) {
    for (int64_t b = 0; b < batch; ++b) {
      const T* vpb = vp + b * nv * 3;
      T* ob = out + b * nv * 3;
      for (int64_t v = v0; v < v1; ++v) {
        const T* t = tm + (v * batch + b) * 12;
        const T x = vpb[v * 3], y = vpb[v * 3 + 1], z = vpb[v * 3 + 2];
        ob[v * 3] = t[0] * x + t[1] * y + t[2] * z + t[3];
        ob[v * 3 + 1] = t[4] * x + t[5] * y + t[6] * z + t[7];
        ob[v * 3 + 2] = t[8] * x + t[9] * y + t[10] * z + t[11];
      }
    }
  });
}

template <class T>
void apply_backward_kernel(const T* tm, const T* vp, const T* g, int64_t nv, int64_t batch, T* gt,
                           T* gvp) {
  at::parallel_for(0, nv, 512, [&](int64_t v0, int64_t v1) {
    for (int64_t b = 0; b < batch; ++b) {
      const T* vpb = vp + b * nv * 3;
      const T* gb = g + b * nv * 3;
      T* gvb = gvp ? gvp + b * nv * 3 : nullptr;
      for (int64_t v = v0; v < v1; ++v) {
        const T* gi = gb + v * 3;
        if (gt) {
          T* o = gt + (v * batch + b) * 12;
          const T x = vpb[v * 3], y = vpb[v * 3 + 1], z = vpb[v * 3 + 2];
          for (int i = 0; i < 3; ++i) {
            o[i * 4] = gi[i] * x;
            o[i * 4 + 1] = gi[i] * y;
            o[i * 4 + 2] = gi[i] * z;
            o[i * 4 + 3] = gi[i];
          }
        }
        if (gvb) {
          const T* t = tm + (v * batch + b) * 12;
          for (int k = 0; k < 3; ++k)
            gvb[v * 3 + k] = gi[0] * t[k] + gi[1] * t[4 + k] + gi[2] * t[8 + k];
        }
      }
    }
  });
}

struct ApplyFunction : public torch::autograd::Function<ApplyFunction> {
  // tm [V,B*12], vp [B,V,3] -> [B,V,3]
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& tm_in,
                            const at::Tensor& vp_in) {
    auto tm = tm_in.contiguous();
    auto vp = vp_in.contiguous();
    const int64_t b = vp.size(0), nv = vp.size(1);
    auto out = torch::empty({b, nv, 3}, vp.options());
    AT_DISPATCH_FLOATING_TYPES(vp.scalar_type(), "skin_apply", [&] {
      apply_forward_kernel<scalar_t>(tm.data_ptr<scalar_t>(), vp.data_ptr<scalar_t>(), nv, b,
                                     out.data_ptr<scalar_t>());
    });
    ctx->save_for_backward({tm, vp});
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    auto saved = ctx->get_saved_variables();
    const auto& tm = saved[0];
    const auto& vp = saved[1];
    auto g = grads[0].contiguous();
    const int64_t b = vp.size(0), nv = vp.size(1);
    const bool need_t = ctx->needs_input_grad(0), need_vp = ctx->needs_input_grad(1);
    at::Tensor gt = need_t ? torch::empty_like(tm) : at::Tensor();
    at::Tensor gvp = need_vp ? torch::empty_like(vp) : at::Tensor();
    if (need_t || need_vp) {
      AT_DISPATCH_FLOATING_TYPES(vp.scalar_type(), "skin_apply_backward", [&] {
        apply_backward_kernel<scalar_t>(tm.data_ptr<scalar_t>(), vp.data_ptr<scalar_t>(),
                                        g.data_ptr<scalar_t>(), nv, b,
                                        need_t ? gt.data_ptr<scalar_t>() : nullptr,
                                        need_vp ? gvp.data_ptr<scalar_t>() : nullptr);
      });
    }
    return {gt, gvp};
  }
};

// ---------------------------------------------------------------------------
// Skinning with gradients, fused (body/skin_grad.h): forward and backward
// without the [V,B,12] blended transforms in memory. The GEMM route above
// writes them in the forward (W·A), and its backward writes their gradient
// and reads both back strided, then runs Wᵀ·dT: at B = 32 on an AVX2 machine
// that was ~35 of the ~45 ms of a forward+backward (docs/performance.md).
// Recomputing T in the backward costs one more pass of Σ_j w_j A_j.
struct SkinFunction : public torch::autograd::Function<SkinFunction> {
  // rel [B,J,3,4], vp [B,V,3], weights [V,J] (no gradient) -> [B,V,3]
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& rel_in,
                            const at::Tensor& vp_in, const at::Tensor& weights) {
    auto a = rel_in.contiguous();
    auto vp = vp_in.contiguous();
    auto w = weights.contiguous();
    const int64_t b = vp.size(0), nv = vp.size(1), nj = a.size(1);
    auto out = torch::empty({b, nv, 3}, vp.options());
    AT_DISPATCH_FLOATING_TYPES(vp.scalar_type(), "skin_forward", [&] {
      skin_forward(w.data_ptr<scalar_t>(), a.data_ptr<scalar_t>(), vp.data_ptr<scalar_t>(), nv,
                   nj, b, out.data_ptr<scalar_t>());
    });
    ctx->save_for_backward({a, vp});
    ctx->saved_data["weights"] = w;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    auto saved = ctx->get_saved_variables();
    const auto& a = saved[0];
    const auto& vp = saved[1];
    const auto w = ctx->saved_data["weights"].toTensor();
    const bool need_a = ctx->needs_input_grad(0), need_vp = ctx->needs_input_grad(1);
    if (!need_a && !need_vp) return {at::Tensor(), at::Tensor(), at::Tensor()};
    auto g = grads[0].contiguous();
    const int64_t b = vp.size(0), nv = vp.size(1), nj = a.size(1);
    auto ga = torch::empty_like(a);
    at::Tensor gvp = need_vp ? torch::empty_like(vp) : at::Tensor();
    AT_DISPATCH_FLOATING_TYPES(vp.scalar_type(), "skin_backward", [&] {
      skin_backward(w.data_ptr<scalar_t>(), a.data_ptr<scalar_t>(), vp.data_ptr<scalar_t>(),
                    g.data_ptr<scalar_t>(), nv, nj, b, ga.data_ptr<scalar_t>(),
                    need_vp ? gvp.data_ptr<scalar_t>() : nullptr);
    });
    return {need_a ? ga : at::Tensor(), gvp, at::Tensor()};
  }
};

void check_same(const at::Tensor& ref, const at::Tensor& t, const char* fn, const char* arg) {
  TORCH_CHECK(t.scalar_type() == ref.scalar_type() && t.device() == ref.device(), fn,
              ": argument '", arg, "' must have dtype ", ref.scalar_type(), " on ", ref.device(),
              ", got ", t.scalar_type(), " on ", t.device());
}

}  // namespace

at::Tensor pose_feature(const at::Tensor& rot_mats) {
  TORCH_CHECK(rot_mats.dim() == 4 && rot_mats.size(2) == 3 && rot_mats.size(3) == 3,
              "pose_feature: argument 'rot_mats' must be [B,J,3,3], got ", rot_mats.sizes());
  const int64_t b = rot_mats.size(0);
  auto eye = torch::eye(3, rot_mats.options());
  return (rot_mats.narrow(1, 1, rot_mats.size(1) - 1) - eye).reshape({b, -1});
}

RigidTransforms rigid_transform(const at::Tensor& rot_mats, const at::Tensor& joints,
                                const std::vector<int64_t>& parents, bool fused) {
  const int64_t nj = static_cast<int64_t>(parents.size());
  TORCH_CHECK(rot_mats.dim() == 4 && rot_mats.size(1) == nj && rot_mats.size(2) == 3 &&
                  rot_mats.size(3) == 3,
              "rigid_transform: argument 'rot_mats' must be [B,", nj, ",3,3], got ",
              rot_mats.sizes());
  TORCH_CHECK(joints.dim() == 3 && joints.size(0) == rot_mats.size(0) && joints.size(1) == nj &&
                  joints.size(2) == 3,
              "rigid_transform: argument 'joints' must be [B,", nj, ",3], got ", joints.sizes());
  check_same(rot_mats, joints, "rigid_transform", "joints");
  for (int64_t i = 0; i < nj; ++i)
    TORCH_CHECK(i == 0 ? parents[i] == -1 : (parents[i] >= 0 && parents[i] < i),
                "rigid_transform: argument 'parents' must have parents[0] = -1 and parents[i] < i");
  if (fused && rot_mats.device().is_cpu()) {
    auto out = ChainFunction::apply(rot_mats, joints, parents);
    return {out[0], out[1]};
  }
  return chain_generic(rot_mats, joints, parents);
}

at::Tensor skin_vertices(const at::Tensor& weights, const at::Tensor& rel_transforms,
                         const at::Tensor& v_posed, bool fused) {
  TORCH_CHECK(
      rel_transforms.dim() == 4 && rel_transforms.size(2) == 3 && rel_transforms.size(3) == 4,
      "skin_vertices: argument 'rel_transforms' must be [B,J,3,4], got ", rel_transforms.sizes());
  const int64_t b = rel_transforms.size(0), nj = rel_transforms.size(1);
  TORCH_CHECK(weights.dim() == 2 && weights.size(1) == nj,
              "skin_vertices: argument 'weights' must be [V,", nj, "], got ", weights.sizes());
  const int64_t nv = weights.size(0);
  TORCH_CHECK(
      v_posed.dim() == 3 && v_posed.size(0) == b && v_posed.size(1) == nv && v_posed.size(2) == 3,
      "skin_vertices: argument 'v_posed' must be [", b, ",", nv, ",3], got ", v_posed.sizes());
  check_same(v_posed, weights, "skin_vertices", "weights");
  check_same(v_posed, rel_transforms, "skin_vertices", "rel_transforms");
  // One GEMM for all bodies: [V,J]·[J,B·12] (better shaped than B GEMMs with
  // N = 12, and no expanded copy of W).
  auto a = rel_transforms.reshape({b, nj, 12}).transpose(0, 1).reshape({nj, b * 12});
  const bool needs_grad =
      at::GradMode::is_enabled() &&
      (weights.requires_grad() || rel_transforms.requires_grad() || v_posed.requires_grad());
  if (fused && v_posed.device().is_cpu() && !needs_grad) {
    auto w = weights.contiguous();
    auto vp = v_posed.contiguous();
    auto out = torch::empty({b, nv, 3}, vp.options());
    if (vp.scalar_type() == at::kFloat && !skin_avx512_available() && skin_avx2_available()) {
      // The forward of the gradient path: AVX2 blocks, body-major A.
      auto rc = rel_transforms.contiguous();
      skin_forward(w.data_ptr<float>(), rc.data_ptr<float>(), vp.data_ptr<float>(), nv, nj, b,
                   out.data_ptr<float>());
      return out;
    }
    auto ac = a.contiguous();
    if (vp.scalar_type() == at::kFloat && skin_avx512_available()) {
      skin_avx512(w.data_ptr<float>(), ac.data_ptr<float>(), vp.data_ptr<float>(), nv, nj, b,
                  out.data_ptr<float>());
      return out;
    }
    AT_DISPATCH_FLOATING_TYPES(vp.scalar_type(), "skin_fused", [&] {
      skin_fused(w.data_ptr<scalar_t>(), ac.data_ptr<scalar_t>(), vp.data_ptr<scalar_t>(), nv, nj,
                 b, out.data_ptr<scalar_t>());
    });
    return out;
  }
  // With gradients: the fused kernels, unless the weights need a gradient
  // too (they do not in BodyModel), then the GEMM route.
  if (fused && v_posed.device().is_cpu() && !weights.requires_grad())
    return SkinFunction::apply(rel_transforms, v_posed, weights);
  auto tm = weights.mm(a);  // [V, B*12]
  if (fused && v_posed.device().is_cpu()) return ApplyFunction::apply(tm, v_posed);
  auto t4 = tm.view({nv, b, 3, 4});
  auto vt = v_posed.transpose(0, 1).unsqueeze(2);                  // [V,B,1,3]
  auto out = (t4.narrow(3, 0, 3) * vt).sum(-1) + t4.select(3, 3);  // [V,B,3]
  return out.transpose(0, 1);
}

LbsOutput lbs(const at::Tensor& betas, const at::Tensor& pose, const at::Tensor& v_template,
              const at::Tensor& shapedirs, const at::Tensor& posedirs,
              const at::Tensor& J_regressor, const std::vector<int64_t>& parents,
              const at::Tensor& weights, bool fused) {
  const int64_t nj = static_cast<int64_t>(parents.size());
  TORCH_CHECK(betas.dim() == 2, "lbs: argument 'betas' must be [B,NB], got ", betas.sizes());
  const int64_t b = betas.size(0), nb = betas.size(1);
  TORCH_CHECK(pose.dim() == 2 && pose.size(0) == b && pose.size(1) == nj * 3,
              "lbs: argument 'pose' must be [B,", nj * 3, "], got ", pose.sizes());
  TORCH_CHECK(v_template.dim() == 2 && v_template.size(1) == 3,
              "lbs: argument 'v_template' must be [V,3], got ", v_template.sizes());
  const int64_t nv = v_template.size(0);
  TORCH_CHECK(shapedirs.dim() == 3 && shapedirs.size(0) == nv && shapedirs.size(1) == 3 &&
                  shapedirs.size(2) == nb,
              "lbs: argument 'shapedirs' must be [V,3,NB] = [", nv, ",3,", nb, "], got ",
              shapedirs.sizes());
  TORCH_CHECK(posedirs.dim() == 3 && posedirs.size(0) == nv && posedirs.size(1) == 3 &&
                  posedirs.size(2) == (nj - 1) * 9,
              "lbs: argument 'posedirs' must be [V,3,", (nj - 1) * 9, "], got ", posedirs.sizes());
  TORCH_CHECK(J_regressor.dim() == 2 && J_regressor.size(0) == nj && J_regressor.size(1) == nv,
              "lbs: argument 'J_regressor' must be [", nj, ",", nv, "], got ", J_regressor.sizes());
  for (auto [t, name] : {std::pair{&pose, "pose"},
                         {&v_template, "v_template"},
                         {&shapedirs, "shapedirs"},
                         {&posedirs, "posedirs"},
                         {&J_regressor, "J_regressor"},
                         {&weights, "weights"}})
    check_same(betas, *t, "lbs", name);

  auto v_shaped = v_template + betas.mm(shapedirs.reshape({nv * 3, nb}).t()).view({b, nv, 3});
  auto joints = torch::matmul(J_regressor, v_shaped);  // [B,J,3]
  auto rot = geometry::axis_angle_to_matrix_smplx(pose.view({b, nj, 3}));
  auto pf = pose_feature(rot);
  auto v_posed = v_shaped + pf.mm(posedirs.reshape({nv * 3, -1}).t()).view({b, nv, 3});
  auto chain = rigid_transform(rot, joints, parents, fused);
  return {skin_vertices(weights, chain.rel_transforms, v_posed, fused), chain.posed_joints};
}

}  // namespace mshape::body
