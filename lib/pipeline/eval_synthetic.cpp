#include "pipeline/eval_synthetic.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "eval/calibration.h"
#include "eval/metrics.h"
#include "geometry/rotation.h"
#include "io/config.h"
#include "model/combine.h"
#include "pipeline/paper_figures.h"
#include "refine/refine.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

namespace {

const char* const kVariantKey[2] = {"clean", "corrupted"};

struct GroupSpec {
  const char* key;
  std::vector<std::vector<int>> groups;  // view indices per group
};

const std::vector<GroupSpec>& synthetic_groups() {
  static const std::vector<GroupSpec> g = {
      {"single", {{0}, {1}, {2}, {3}}},
      {"quadruplets", {{0, 1, 2, 3}}},
      {"pairs_front_left_back_right", {{0, 2}, {1, 3}}},
      {"pairs_front_back_left_right", {{0, 1}, {2, 3}}},
  };
  return g;
}

Distributions concat(const std::vector<Distributions>& parts) {
  auto cat = [&](at::Tensor Distributions::*f) {
    std::vector<torch::Tensor> ts;
    for (auto& p : parts) ts.push_back(p.*f);
    return torch::cat(ts, 0);
  };
  Distributions d;
  d.shape_mean = cat(&Distributions::shape_mean);
  d.shape_var = cat(&Distributions::shape_var);
  d.pose_mean = cat(&Distributions::pose_mean);
  d.pose_var = cat(&Distributions::pose_var);
  d.global_orient = cat(&Distributions::global_orient);
  return d;
}

std::string f2(double x) { return fmt::format("{:.2f}", x); }
std::string f2_or_dash(double x) { return std::isfinite(x) ? f2(x) : std::string("–"); }

// Table 1's rows in the paper's layout.
struct Table1Row {
  const char* groups;
  const char* method;
  const char* key;
};
const std::vector<Table1Row>& table1_rows() {
  static const std::vector<Table1Row> rows = {
      {"Single-Input", "Ours", "single/pc"},
      {"Quadruplets: front + L/R side + back", "Ours + Mean", "quadruplets/mean"},
      {"Quadruplets: front + L/R side + back", "Ours + PC", "quadruplets/pc"},
      {"Pairs: front + L side or back + R side", "Ours + PC", "pairs_front_left_back_right/pc"},
      {"Pairs: front + L side or back + R side", "Ours + Mean", "pairs_front_left_back_right/mean"},
      {"Pairs: front + back or L + R side", "Ours + PC", "pairs_front_back_left_right/pc"},
      {"Pairs: front + back or L + R side", "Ours + Mean", "pairs_front_back_left_right/mean"},
      // Beyond the paper: PC with the training prior divided out (model/combine.h).
      {"Quadruplets: front + L/R side + back", "Ours + PC, prior divided out",
       "quadruplets/pc_prior"},
      {"Pairs: front + L side or back + R side", "Ours + PC, prior divided out",
       "pairs_front_left_back_right/pc_prior"},
      {"Pairs: front + back or L + R side", "Ours + PC, prior divided out",
       "pairs_front_back_left_right/pc_prior"},
      {"Any (for scale)", "Always the mean shape (β = 0)", "mean_shape/-"},
  };
  return rows;
}

}  // namespace

struct SyntheticEvaluator::Scores {
  // PVE-T-SC (mm) per group, by "<group kind>/<method>", in group order.
  std::map<std::string, std::vector<double>> err;
  model::ShapeGaussian pc_quad;   // mean, var [M,NB]: PC of each body's four views
  model::ShapeGaussian pcp_quad;  // the same with the prior divided out
  // Per image: MPJPE-SC, PA-MPJPE (mm), global orientation error (degrees).
  std::vector<double> mpjpe_sc, pa_mpjpe, orient_deg;
  nlohmann::json pose_row;
  std::vector<nlohmann::json> coverage_rows, component_rows;
  std::vector<io::PlotSeries> reliability;
};

SyntheticEvaluator::SyntheticEvaluator(const EvalContext& context) : c_(context) {
  const EvalOptions& o = c_.options;
  root_ = o.data_root.empty() ? kDefaultSyntheticRoot : o.data_root;
  NB_ = c_.predictor.info().num_betas;
  if (!fs::exists(root_ + "/meta.json")) {
    spdlog::info("synthetic set: {} not found, generating it ({} bodies)", root_,
                 o.synthetic.num_bodies);
    SyntheticSetOptions so = o.synthetic;
    so.synth.num_betas = NB_;
    auto body = load_body(c_.predictor.body_model_path(), NB_, "body_model");
    write_synthetic_set(root_, so, body, c_.predictor.body_model_path());
  } else if (fs::exists(root_ + "/generation.yaml")) {
    // An existing set is scored as it is on disk. Say so when it was made
    // with other synthetic.* keys than this run's, which would otherwise be
    // silently ignored (threads and num_bodies change no image: max_samples
    // takes a subset).
    SyntheticSetOptions stored, wanted = o.synthetic;
    wanted.synth.num_betas = NB_;
    try {
      io::load_config(stored, root_ + "/generation.yaml");
      stored.threads = wanted.threads;
      stored.num_bodies = wanted.num_bodies;
      // Sets from before the wild pose families list 5 weights: the missing
      // ones are 0, the same sampler.
      for (auto* w : {&stored.synth.pose_sampler.family_weights,
                      &wanted.synth.pose_sampler.family_weights})
        w->resize(synth::kNumPoseFamilies, 0.0);
      if (io::config_hash(stored) != io::config_hash(wanted))
        spdlog::warn(
            "synthetic set: {} was made with other synthetic.* options than this run's; it is "
            "scored as it is on disk (its generation.yaml); delete the folder or pass another "
            "--data-root to make one with these options",
            root_);
    } catch (const std::exception& e) {
      spdlog::warn("synthetic set: {}/generation.yaml: cannot compare options ({})", root_,
                   e.what());
    }
  }
  set_ = load_synthetic_set(root_);
  auto& body = c_.predictor.body();
  MSHAPE_CHECK(set_.num_vertices == 0 || set_.num_vertices == body->num_vertices(), root_,
               "/meta.json: the set was made with a ", set_.num_vertices,
               "-vertex body model but body_model has ", body->num_vertices(),
               " vertices; regenerate it (delete the folder) or pass its body model");
  MSHAPE_CHECK(set_.betas.size(1) == NB_, root_, "/labels.npz: betas have ", set_.betas.size(1),
               " components but the network predicts ", NB_);
  M_ = o.max_samples > 0 ? std::min<int64_t>(o.max_samples, set_.num_bodies) : set_.num_bodies;
  N_ = M_ * kNumViews;
  encoding_ = c_.predictor.info().encoding;
}

SyntheticEvaluator::~SyntheticEvaluator() = default;

void SyntheticEvaluator::reset() {
  variant_ = 0;
  next_ = 0;
  bar_.reset();
  for (int v = 0; v < 2; ++v) {
    parts_[v].clear();
    refined_[v].clear();
  }
}

std::optional<EvalInputs> SyntheticEvaluator::next_inputs() {
  if (next_ >= N_) {
    if (bar_) bar_->finish();
    bar_.reset();
    if (variant_ == 1) return std::nullopt;
    variant_ = 1;
    next_ = 0;
  }
  if (!bar_)
    bar_ = std::make_unique<ProgressBar>(
        N_, std::string(c_.options.refine ? "predict + refine " : "predict ") +
                kVariantKey[variant_]);
  const int64_t n = std::min(proxy_chunk(encoding_.resolution), N_ - next_);
  EvalInputs in;
  in.variant = variant_;
  in.begin = next_;
  in.proxies = make_synthetic_proxies(set_, variant_, next_, n, encoding_);
  if (c_.options.refine) {
    // The proxy's heatmap maxima and silhouette are the evidence (what the
    // front end would give). camera [M,4,2,4] = (fx, fy, cx, cy) in stored
    // pixels, per view and variant; the generator's pixels are square (fx = fy).
    const auto cam_t = set_.camera.view({-1, 2, 4}).select(1, in.variant).contiguous();  // [M*4,4]
    const auto cam = cam_t.accessor<float, 2>();
    const double Rs = set_.resolution;
    for (int64_t k = 0; k < in.size(); ++k) {
      refine::Target t = refine::target_from_tensor(in.proxies[k].contiguous());
      if (c_.options.refine_known_camera) {
        // Normalised crop coordinates are resolution-free: n = 2u/R − 1.
        const auto c = cam[in.begin + k];
        t.focal = 2.0 * c[0] / Rs * c_.options.refine_focal_scale;
        t.principal = {2.0 * c[2] / Rs - 1.0, 2.0 * c[3] / Rs - 1.0};
      }
      in.targets.push_back(std::move(t));
    }
  }
  next_ += n;
  return in;
}

void SyntheticEvaluator::process(const EvalInputs& in, const Distributions& outputs) {
  // Each image its own group.
  Distributions dist =
      c_.options.refine ? refined_[in.variant].refine_each(c_, outputs, in.targets) : outputs;
  parts_[in.variant].push_back(std::move(dist));
  if (bar_) bar_->tick(in.size());
}

// The trivial baseline for scale: always predicting the mean shape (β = 0),
// PVE-T-SC per body; it does not depend on the input (same for both variants).
std::vector<double> SyntheticEvaluator::mean_shape_errors() {
  std::vector<double> out;
  const auto beta_true = set_.betas.slice(0, 0, M_);
  for (int64_t i = 0; i < M_; i += kErrorChunk) {
    const int64_t n = std::min<int64_t>(kErrorChunk, M_ - i);
    const auto tt = c_.predictor.tpose_vertices(beta_true.slice(0, i, i + n));
    const auto tz = c_.predictor.tpose_vertices(torch::zeros({n, NB_}, torch::kFloat));
    const auto ei = to_doubles(eval::error_sc(tz, tt) * 1000.0);
    out.insert(out.end(), ei.begin(), ei.end());
  }
  return out;
}

namespace {

using Scores = SyntheticEvaluator::Scores;

// Fills s.err (PVE-T-SC of every group kind and method: combined shapes of
// each body's groups, in chunks), s.pc_quad and s.pcp_quad.
void score_groups(DistributionPredictor& predictor, const Distributions& d,
                  const at::Tensor& beta_true, int64_t M, int NB, double prior_var, Scores& s) {
  const auto mu = d.shape_mean.view({M, kNumViews, NB});
  const auto var = d.shape_var.view({M, kNumViews, NB});
  s.pc_quad = {torch::empty({M, NB}, torch::kFloat), torch::empty({M, NB}, torch::kFloat)};
  s.pcp_quad = {torch::empty({M, NB}, torch::kFloat), torch::empty({M, NB}, torch::kFloat)};
  for (const GroupSpec& spec : synthetic_groups()) {
    using model::ShapeCombination;
    const std::string key = spec.key;
    // The views of each group, the same for every body.
    std::vector<torch::Tensor> views;
    for (const auto& g : spec.groups)
      views.push_back(torch::tensor(std::vector<int64_t>(g.begin(), g.end()), torch::kInt64));
    for (const ShapeCombination how :
         {ShapeCombination::kPc, ShapeCombination::kMean, ShapeCombination::kPcPrior}) {
      const std::string method = enum_name(how);  // the Table-1 key's second half
      if (key == "single" && how != ShapeCombination::kPc) continue;
      const bool keep_quad = key == "quadruplets" && how != ShapeCombination::kMean;
      std::vector<torch::Tensor> shapes;
      std::vector<int64_t> body_of;
      for (int64_t b = 0; b < M; ++b) {
        for (const auto& idx : views) {
          const auto m = mu[b].index_select(0, idx), v = var[b].index_select(0, idx);
          const auto comb = model::combine_shapes(how, m, v, prior_var);
          shapes.push_back(comb.mean.to(torch::kFloat));
          body_of.push_back(b);
          if (keep_quad) {
            auto& quad = how == ShapeCombination::kPc ? s.pc_quad : s.pcp_quad;
            quad.mean[b].copy_(comb.mean);
            quad.var[b].copy_(comb.var);
          }
        }
      }
      const auto pred = torch::stack(shapes);
      const auto bodies = torch::tensor(body_of, torch::kInt64);
      std::vector<double> e;
      for (int64_t i = 0; i < pred.size(0); i += kErrorChunk) {
        const int64_t n = std::min<int64_t>(kErrorChunk, pred.size(0) - i);
        const auto tp = predictor.tpose_vertices(pred.slice(0, i, i + n));
        const auto tt =
            predictor.tpose_vertices(beta_true.index_select(0, bodies.slice(0, i, i + n)));
        const auto ei = to_doubles(eval::error_sc(tp, tt) * 1000.0);
        e.insert(e.end(), ei.begin(), ei.end());
      }
      s.err[key + "/" + method] = e;
    }
  }
}

// Pose of single images (as the field measures it; trainer.h "Validation"):
// MPJPE-SC and PA-MPJPE over the body model's 24 posed joints (predicted
// β, θ, γ against the true ones), and the geodesic angle between the
// predicted and true global rotation (body frame; the camera flip cancels),
// appended per image to s.mpjpe_sc, s.pa_mpjpe and s.orient_deg.
void score_pose(body::BodyModelImpl& body, const c10::Device& device, const Distributions& d,
                const at::Tensor& beta_true, const at::Tensor& pose_true, int64_t N,
                Scores& s) {
  torch::NoGradGuard no_grad;
  const auto beta_img = beta_true.repeat_interleave(kNumViews, 0);
  for (int64_t i = 0; i < N; i += kErrorChunk) {
    const int64_t n = std::min<int64_t>(kErrorChunk, N - i);
    const auto dev = [&](const torch::Tensor& x) {
      return x.slice(0, i, i + n).to(device, torch::kFloat).contiguous();
    };
    const auto pt = pose_true.slice(0, i, i + n);
    const auto jp =
        body.forward_joints(dev(d.shape_mean), dev(d.pose_mean), dev(d.global_orient)).joints;
    const auto jt = body.forward_joints(dev(beta_img),
                                        pt.slice(1, 3).to(device, torch::kFloat).contiguous(),
                                        pt.slice(1, 0, 3).to(device, torch::kFloat).contiguous())
                        .joints;
    const auto e_sc = to_doubles(eval::error_sc(jp, jt).cpu() * 1000.0);
    const auto e_pa = to_doubles(eval::error_pa(jp, jt).cpu() * 1000.0);
    const auto r_pred =
        geometry::axis_angle_to_matrix(d.global_orient.slice(0, i, i + n).to(torch::kFloat64));
    const auto r_true = geometry::axis_angle_to_matrix(pt.slice(1, 0, 3).to(torch::kFloat64));
    const auto e_or = to_doubles(eval::rotation_geodesic_error(r_pred, r_true) * (180.0 / M_PI));
    s.mpjpe_sc.insert(s.mpjpe_sc.end(), e_sc.begin(), e_sc.end());
    s.pa_mpjpe.insert(s.pa_mpjpe.end(), e_pa.begin(), e_pa.end());
    s.orient_deg.insert(s.orient_deg.end(), e_or.begin(), e_or.end());
  }
}

// Per component of β (beyond the paper): which shape directions the proxies
// reveal. R² = 1 − MSE / variance of the true β over the set (0: no better
// than predicting the set's mean β, 1: exact).
std::vector<nlohmann::json> component_rows(const Distributions& d, const at::Tensor& beta_true,
                                           const at::Tensor& pc_quad_mean, int NB,
                                           const char* variant) {
  std::vector<nlohmann::json> rows;
  const auto bt = beta_true.to(torch::kDouble);
  const auto var_true = bt.var(0, /*unbiased=*/false);
  const auto mse1 =
      (d.shape_mean.to(torch::kDouble) - bt.repeat_interleave(kNumViews, 0)).pow(2).mean(0);
  const auto mse4 = (pc_quad_mean.to(torch::kDouble) - bt).pow(2).mean(0);
  const auto sig = d.shape_var.to(torch::kDouble).sqrt().mean(0);
  for (int k = 0; k < NB; ++k) {
    // One body (or identical ones) has no spread: R² is undefined, written as null.
    const double vt = var_true[k].item<double>();
    const auto r2 = [&](const torch::Tensor& mse) {
      return num_or_null(vt > 0 ? 1.0 - mse[k].item<double>() / vt : NAN);
    };
    nlohmann::json r;
    r["variant"] = variant;
    r["component"] = int64_t(k + 1);
    r["true_std"] = std::sqrt(vt);
    r["rmse_single"] = std::sqrt(mse1[k].item<double>());
    r["r2_single"] = r2(mse1);
    r["mean_sigma_single"] = sig[k].item<double>();
    r["rmse_pc_quadruplets"] = std::sqrt(mse4[k].item<double>());
    r["r2_pc_quadruplets"] = r2(mse4);
    rows.push_back(r);
  }
  return rows;
}

}  // namespace

SyntheticEvaluator::Scores SyntheticEvaluator::score_variant(
    int variant, const Distributions& d, const std::vector<double>& mean_shape) {
  const char* vk = kVariantKey[variant];
  const auto beta_true = set_.betas.slice(0, 0, M_);
  Scores s;
  score_groups(c_.predictor, d, beta_true, M_, NB_, c_.predictor.info().shape_prior_var, s);
  s.err["mean_shape/-"] = mean_shape;

  const auto pose_true = set_.poses.slice(0, 0, M_).reshape({N_, 72});
  score_pose(*c_.predictor.body(), c_.device, d, beta_true, pose_true, N_, s);
  s.pose_row["variant"] = vk;
  s.pose_row["num_images"] = N_;
  s.pose_row["mpjpe_sc_mm"] = num_or_null(mean_of(s.mpjpe_sc));
  s.pose_row["pa_mpjpe_mm"] = num_or_null(mean_of(s.pa_mpjpe));
  s.pose_row["orient_median_deg"] = num_or_null(median_of(s.orient_deg));
  s.pose_row["orient_mean_deg"] = num_or_null(mean_of(s.orient_deg));

  // Calibration (beyond the paper).
  const auto levels = c_.options.calibration_levels.empty() ? eval::default_levels()
                                                             : c_.options.calibration_levels;
  const auto z_beta =
      eval::abs_z_scores(beta_true.repeat_interleave(kNumViews, 0), d.shape_mean, d.shape_var);
  const auto z_theta = eval::abs_z_scores(pose_true.slice(1, 3), d.pose_mean, d.pose_var);
  const auto z_pc = eval::abs_z_scores(beta_true, s.pc_quad.mean, s.pc_quad.var);
  const auto z_pcp = eval::abs_z_scores(beta_true, s.pcp_quad.mean, s.pcp_quad.var);
  struct Item {
    std::string key;
    std::string label;
    std::string plot_label;  // ASCII (the plot's Hershey font has no Greek); "": not plotted
    torch::Tensor z;
  };
  std::vector<Item> items = {{"shape", "shape β (single)", "beta", z_beta},
                             {"pose", "body pose θ (single)", "theta", z_theta}};
  // θ dimensions that the set itself hardly varies (the original sampler holds
  // 40 of the 69 within 0.06 rad on the default set: hands, feet, collars, the
  // knees' off-axis components) are inside any σ a network learnt on wider
  // poses, so their near-100 % coverage would hide the calibration of the
  // others. Both parts are scored apart; the whole-θ row stays the headline.
  if (c_.options.calibration_varied_std > 0) {
    const auto spread = pose_true.slice(1, 3).to(torch::kFloat64).std(0, /*unbiased=*/false);
    const auto varied = (spread >= c_.options.calibration_varied_std).nonzero().reshape(-1);
    const auto fixed = (spread < c_.options.calibration_varied_std).nonzero().reshape(-1);
    const std::string thr = fmt::format("{:g}", c_.options.calibration_varied_std);
    if (varied.numel() > 0 && fixed.numel() > 0) {
      items.push_back({"pose_varied",
                       fmt::format("body pose θ (single), the {} dims with set spread ≥ {} rad",
                                   varied.numel(), thr),
                       "", z_theta.index_select(1, varied)});
      items.push_back({"pose_near_constant",
                       fmt::format("body pose θ (single), the {} dims with set spread < {} rad",
                                   fixed.numel(), thr),
                       "", z_theta.index_select(1, fixed)});
    }
  }
  items.push_back({"shape_pc_quadruplets", "shape β (PC, quadruplets)", "beta PC x4", z_pc});
  items.push_back({"shape_pc_prior_quadruplets", "shape β (PC, prior divided out, quadruplets)",
                   "beta PC/prior x4", z_pcp});
  for (const Item& it : items) {
    const auto curve = eval::reliability_curve(it.z, levels);
    nlohmann::json r;
    r["group"] = it.key;
    r["label"] = it.label;
    r["variant"] = vk;
    r["num_values"] = it.z.numel();
    r["within_1sigma"] = eval::coverage(it.z, 1.0);
    r["within_2sigma"] = eval::coverage(it.z, 2.0);
    r["mean_abs_gap"] = curve.mean_abs_gap();
    r["expected"] = nlohmann::json(curve.expected);
    r["observed"] = nlohmann::json(curve.observed);
    s.coverage_rows.push_back(r);
    if (!it.plot_label.empty())
      s.reliability.push_back({it.plot_label + ", " + vk, curve.expected, curve.observed});
  }
  s.component_rows = component_rows(d, beta_true, s.pc_quad.mean, NB_, vk);
  return s;
}

// The sections beyond Table 1: pose of single images, calibration of the
// Gaussians, per-component β figures (markdown appended to md; their
// results.json rows and the reliability diagram's series).
void SyntheticEvaluator::beyond_paper_tables(const std::vector<Scores>& scores, std::string& md,
                                             nlohmann::json& pose_rows,
                                             nlohmann::json& coverage_rows,
                                             nlohmann::json& component_rows,
                                             std::vector<io::PlotSeries>& rel_series) {
  md +=
      "\n## Pose, single images\n\n"
      "Mean prediction against the truth: MPJPE-SC and PA-MPJPE over the body model's 24 posed "
      "joints (mm), and the geodesic angle between the predicted and true global rotation "
      "(degrees).\n\n";
  MarkdownTable tp({"Input", "MPJPE-SC (mm)", "PA-MPJPE (mm)", "orientation median (°)",
                    "orientation mean (°)"});
  pose_rows = nlohmann::json::array();
  for (int v = 0; v < 2; ++v) {
    const Scores& s = scores[size_t(v)];
    pose_rows.push_back(s.pose_row);
    tp.row({kVariantKey[v], mm(mean_of(s.mpjpe_sc)), mm(mean_of(s.pa_mpjpe)),
            mm(median_of(s.orient_deg)), mm(mean_of(s.orient_deg))});
  }
  md += tp.str();
  md +=
      "\n## Calibration of the predicted Gaussians (beyond the paper)\n\n"
      "Fraction of true parameters inside the predicted central intervals μ ± σ and μ ± 2σ "
      "(ideal 68.3 % and 95.4 %); gap = mean |observed − nominal| over the reliability "
      "diagram's levels (reliability.png).\n\n";
  MarkdownTable tc({"Parameters", "Input", "within 1σ", "within 2σ", "mean gap"});
  coverage_rows = nlohmann::json::array();
  rel_series = {{"ideal", {0.0, 1.0}, {0.0, 1.0}}};
  for (const Scores& s : scores) {
    for (const nlohmann::json& r : s.coverage_rows) {
      coverage_rows.push_back(r);
      tc.row({r.at("label").get<std::string>(), r.at("variant").get<std::string>(),
              pct(r.at("within_1sigma").get<double>()), pct(r.at("within_2sigma").get<double>()),
              fmt::format("{:.3f}", r.at("mean_abs_gap").get<double>())});
    }
    rel_series.insert(rel_series.end(), s.reliability.begin(), s.reliability.end());
  }
  md += tc.str();
  md +=
      "\n## Shape components (beyond the paper)\n\n"
      "Per component of β: spread of the true values over the set, error of the single-image "
      "mean and of the PC quadruplet mean, R² = 1 − MSE / variance (0: no better than the "
      "set's mean β), and the mean predicted σ.\n\n";
  MarkdownTable tk({"Input", "β", "true σ", "RMSE single", "R² single", "mean σ single",
                    "RMSE PC x4", "R² PC x4"});
  component_rows = nlohmann::json::array();
  const auto num = [](const nlohmann::json& x) {
    return x.is_null() ? std::nan("") : x.get<double>();
  };
  for (const Scores& s : scores)
    for (const nlohmann::json& r : s.component_rows) {
      component_rows.push_back(r);
      tk.row({r.at("variant").get<std::string>(), std::to_string(r.at("component").get<int64_t>()),
              f2_or_dash(num(r.at("true_std"))), f2_or_dash(num(r.at("rmse_single"))),
              f2_or_dash(num(r.at("r2_single"))), f2_or_dash(num(r.at("mean_sigma_single"))),
              f2_or_dash(num(r.at("rmse_pc_quadruplets"))),
              f2_or_dash(num(r.at("r2_pc_quadruplets")))});
    }
  md += tk.str();
}

EvalResult SyntheticEvaluator::summarize(EvalReport& report) {
  const EvalOptions& o = c_.options;
  const std::vector<double> mean_shape = mean_shape_errors();
  std::vector<std::string> columns = {"image", "body", "view", "variant", "pve_t_sc_mm",
                                      "quadruplet_pc_pve_t_sc_mm", "quadruplet_mean_pve_t_sc_mm",
                                      "shape_std_mean", "pose_std_mean", "mpjpe_sc_mm",
                                      "pa_mpjpe_mm", "orient_err_deg"};
  if (o.refine) RefinementLog::add_csv_columns(columns);
  CsvTable csv(columns);
  std::vector<Scores> scores;
  std::vector<std::pair<std::string, std::vector<double>>> sorted;
  for (int variant = 0; variant < 2; ++variant) {
    const Distributions d = concat(parts_[variant]);
    scores.push_back(score_variant(variant, d, mean_shape));
    const Scores& s = scores.back();
    const char* vk = kVariantKey[variant];
    const auto& single = s.err.at("single/pc");
    const auto& qpc = s.err.at("quadruplets/pc");
    const auto& qmean = s.err.at("quadruplets/mean");
    const auto sstd = to_doubles(d.shape_var.sqrt().mean(1));
    const auto pstd = to_doubles(d.pose_var.sqrt().mean(1));
    for (int64_t i = 0; i < N_; ++i) {
      const int64_t b = i / kNumViews;
      std::vector<std::string> row = {
          std::to_string(i), std::to_string(b), kViewNames[i % kNumViews], vk,
          f3(single[size_t(i)]), f3(qpc[size_t(b)]), f3(qmean[size_t(b)]),
          fmt::format("{:.5f}", sstd[size_t(i)]), fmt::format("{:.5f}", pstd[size_t(i)]),
          f3(s.mpjpe_sc[size_t(i)]), f3(s.pa_mpjpe[size_t(i)]), f3(s.orient_deg[size_t(i)])};
      if (o.refine) refined_[variant].add_csv_cells(row, size_t(i));
      csv.row(row);
    }
    sorted.push_back({std::string("single, ") + vk, single});
    sorted.push_back({std::string("Mean x4, ") + vk, qmean});
    sorted.push_back({std::string("PC x4, ") + vk, qpc});
  }

  // Table 1 in the paper's layout.
  nlohmann::json table = nlohmann::json::array();
  std::string& md = report.md();
  md += "# Synthetic evaluation set (paper Table 1)\n\n" + model_md(c_);
  md += fmt::format(
      "Set: `{}`, {} bodies x 4 views (front, back, left, right), {}² stored, "
      "proxies rebuilt at {}².\n\n",
      root_, M_, set_.resolution, encoding_.resolution);
  if (o.refine)
    md += RefinementLog::md(
        "its proxy's heatmap maxima and silhouette",
        o.refine_known_camera
            ? (o.refine_focal_scale == 1.0
                   ? std::string("through each image's true camera (`refine_known_camera=true`: "
                                 "the set's focal length and principal point)")
                   : str_cat("through each image's camera with its focal length × ",
                             o.refine_focal_scale,
                             " (`refine_focal_scale`) and its true principal point"))
            : std::string("through the weak-perspective camera (`refine_known_camera=false`)"));
  md += "PVE-T-SC (mm), lower is better; paper figures beside ours.\n\n";
  MarkdownTable t1({"Input groups", "Method", "Clean (ours)", "Clean (paper)", "Corrupted (ours)",
                    "Corrupted (paper)"});
  for (const Table1Row& r : table1_rows()) {
    const double cl = mean_of(scores[0].err.at(r.key)), co = mean_of(scores[1].err.at(r.key));
    const double pcl = published_figure("synthetic", r.key, "clean");
    const double pco = published_figure("synthetic", r.key, "corrupted");
    nlohmann::json j;
    j["input_groups"] = r.groups;
    j["method"] = r.method;
    j["key"] = r.key;
    j["clean"] = num_or_null(cl);
    j["corrupted"] = num_or_null(co);
    j["paper_clean"] = num_or_null(pcl);
    j["paper_corrupted"] = num_or_null(pco);
    j["num_groups"] = int64_t(scores[0].err.at(r.key).size());
    table.push_back(j);
    t1.row({r.groups, r.method, mm(cl), mm(pcl), mm(co), mm(pco)});
  }
  md += t1.str();
  nlohmann::json pose_rows, coverage_rows, component_rows;
  std::vector<io::PlotSeries> rel_series;
  beyond_paper_tables(scores, md, pose_rows, coverage_rows, component_rows, rel_series);
  md +=
      "\nFiles: per_sample.csv (per image), groups.csv (per group), sorted_errors.png, "
      "reliability.png, config.yaml.\n";

  CsvTable gcsv({"variant", "groups", "method", "group", "pve_t_sc_mm"});
  for (int variant = 0; variant < 2; ++variant)
    for (const auto& kv : scores[size_t(variant)].err) {
      const auto slash = kv.first.find('/');
      for (size_t g = 0; g < kv.second.size(); ++g)
        gcsv.row({kVariantKey[variant], kv.first.substr(0, slash), kv.first.substr(slash + 1),
                  std::to_string(g), f3(kv.second[g])});
    }
  report.write_csv("groups.csv", gcsv);
  report.write_csv("per_sample.csv", csv);
  report.sorted_errors_plot("sorted_errors.png", "synthetic set: sorted per-sample PVE-T-SC",
                            "PVE-T-SC (mm)", sorted);
  io::PlotOptions rp;
  rp.title = "reliability of the predicted Gaussians (synthetic set)";
  rp.x_label = "nominal coverage of mu +- k sigma";
  rp.y_label = "observed coverage";
  report.line_plot("reliability.png", rel_series, rp);

  EvalResult res;
  res.results["dataset"] = "synthetic";
  res.results["data_root"] = root_;
  res.results["num_bodies"] = M_;
  res.results["model"] = model_json(c_);
  res.results["table1_pve_t_sc_mm"] = table;
  res.results["calibration"] = coverage_rows;
  res.results["shape_components"] = component_rows;
  res.results["pose_single"] = pose_rows;
  if (o.refine) {
    nlohmann::json refine_json;
    for (int v = 0; v < 2; ++v) refine_json[kVariantKey[v]] = refined_[v].json();
    refine_json["camera"] = o.refine_known_camera ? "known" : kWeakCameraKey;
    if (o.refine_known_camera) refine_json["focal_scale"] = o.refine_focal_scale;
    res.results["refinement"] = refine_json;
  }
  res.markdown = md;
  return res;
}

}  // namespace mshape::pipeline
