#include "pipeline/evaluate.h"

#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "data/proxy.h"
#include "encoding/proxy.h"
#include "data/pw3d.h"
#include "data/ssp3d.h"
#include "eval/calibration.h"
#include "eval/metrics.h"
#include "geometry/rotation.h"
#include "io/config.h"
#include "io/image.h"
#include "io/plot.h"
#include "model/combine.h"
#include "render/camera.h"
#include "render/rasterizer.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

namespace {

constexpr int64_t kChunk = 256;  // samples per error chunk (bounds memory)

// Proxies per prepare/predict chunk: at most ~256 MB of float32 proxies.
int64_t proxy_chunk(int resolution) {
  const int64_t per = int64_t(18) * resolution * resolution;
  return std::clamp<int64_t>((int64_t(1) << 26) / per, 16, 256);
}

std::string mm(double x) { return std::isfinite(x) ? fmt::format("{:.1f}", x) : "–"; }
std::string pct(double x) { return fmt::format("{:.1f} %", 100.0 * x); }
io::Json num_or_null(double x) { return std::isfinite(x) ? io::Json(x) : io::Json(); }

double mean_of(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0;
  for (double x : v) s += x;
  return s / double(v.size());
}

// Median (mean of the two middle values for an even count); NaN when empty.
double median_of(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  const size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  const double hi = v[h];
  if (v.size() % 2) return hi;
  return 0.5 * (hi + *std::max_element(v.begin(), v.begin() + h));
}

std::vector<double> to_vec(const torch::Tensor& t) {
  const auto c = t.to(torch::kFloat64).contiguous().reshape(-1);
  return std::vector<double>(c.data_ptr<double>(), c.data_ptr<double>() + c.numel());
}

// Sorted per-sample error curves (paper Fig. 5): x = rank as a fraction.
io::PlotSeries sorted_series(const std::string& label, std::vector<double> errors) {
  std::sort(errors.begin(), errors.end());
  io::PlotSeries s;
  s.label = label;
  for (size_t i = 0; i < errors.size(); ++i) {
    s.x.push_back(errors.size() > 1 ? double(i) / double(errors.size() - 1) : 0.0);
    s.y.push_back(errors[i]);
  }
  return s;
}

body::BodyModel load_body(const std::string& path, int num_betas, const char* key) {
  MSHAPE_CHECK(!path.empty(), key, ": body model path is empty");
  MSHAPE_CHECK(fs::exists(path), path, " (", key,
               "): body model not found (scripts/setup.sh builds the open body model; SMPL files "
               "are converted by scripts/, see docs/body_models.md)");
  body::BodyModelOptions bo;
  bo.model_path = path;
  bo.num_betas = num_betas;
  return body::BodyModel(bo);
}

// "gendered" or "neutral": what gender = auto | neutral | gendered means for
// these options (auto: gendered when both gendered files are given).
GroundTruthGender ground_truth_gender(const EvalOptions& o) {
  if (o.gender != GroundTruthGender::kAuto) return o.gender;
  return !o.body_model_male.empty() && !o.body_model_female.empty() ? GroundTruthGender::kGendered
                                                                    : GroundTruthGender::kNeutral;
}

// Ground-truth body models by gender ('n' neutral, 'm', 'f').
class GroundTruthBodies {
 public:
  GroundTruthBodies(const EvalOptions& o, const std::string& neutral_path, int num_betas,
                    const c10::Device& device)
      : gendered_(ground_truth_gender(o) == GroundTruthGender::kGendered), device_(device) {
    if (gendered_) {
      MSHAPE_CHECK(!o.body_model_male.empty() && !o.body_model_female.empty(),
                   "gender=gendered needs body_model_male and body_model_female (SMPL-format npz "
                   "files, docs/body_models.md)");
      add('m', o.body_model_male, num_betas, "body_model_male");
      add('f', o.body_model_female, num_betas, "body_model_female");
    } else {
      add('n', neutral_path, num_betas, "body_model");
    }
  }
  body::BodyModel& model(char gender) {
    const char g = gendered_ ? gender : 'n';
    auto it = models_.find(g);
    MSHAPE_CHECK(it != models_.end(), "no ground-truth body model for gender '", gender, "'");
    return it->second;
  }
  int64_t num_vertices() { return models_.begin()->second->num_vertices(); }
  // Per-row model by gender; fn(model, rows) for each gender group.
  torch::Tensor tpose(const torch::Tensor& betas, const std::vector<char>& genders) {
    return by_gender(genders, betas.size(0), [&](body::BodyModel& m, const torch::Tensor& idx) {
      return m->tpose(betas.index_select(0, idx).to(device_, torch::kFloat)).vertices;
    });
  }
  torch::Tensor posed(const torch::Tensor& betas, const torch::Tensor& pose72,
                      const std::vector<char>& genders) {
    return by_gender(genders, betas.size(0), [&](body::BodyModel& m, const torch::Tensor& idx) {
      const auto p = pose72.index_select(0, idx).to(device_, torch::kFloat);
      return m
          ->forward(betas.index_select(0, idx).to(device_, torch::kFloat),
                    p.slice(1, 3).contiguous(), p.slice(1, 0, 3).contiguous())
          .vertices;
    });
  }

 private:
  void add(char g, const std::string& path, int num_betas, const char* key) {
    auto m = load_body(path, num_betas, key);
    m->to(device_, torch::kFloat);
    models_.emplace(g, m);
  }
  template <class F>
  torch::Tensor by_gender(const std::vector<char>& genders, int64_t n, F&& fn) {
    torch::NoGradGuard no_grad;
    MSHAPE_CHECK(int64_t(genders.size()) == n, "ground truth: ", genders.size(), " genders for ", n,
                 " rows");
    torch::Tensor out;
    for (char g : {'n', 'm', 'f'}) {
      std::vector<int64_t> rows;
      for (int64_t i = 0; i < n; ++i)
        if ((gendered_ ? genders[i] : 'n') == g) rows.push_back(i);
      if (rows.empty()) continue;
      const auto idx = torch::tensor(rows, torch::kInt64);
      const auto v = fn(model(g), idx).to(torch::kCPU);
      if (!out.defined()) out = torch::empty({n, v.size(1), 3}, torch::kFloat);
      out.index_copy_(0, idx, v);
    }
    return out;
  }
  bool gendered_;
  c10::Device device_;
  std::map<char, body::BodyModel> models_;
};

struct Context {
  EvalOptions o;
  std::string out;
  c10::Device device{c10::kCPU};
  std::unique_ptr<Predictor> predictor;
  std::string body_model_path;
};

// proxies = detector: the front end on the dataset's photos (evaluate.h).
class DetectorProxies {
 public:
  DetectorProxies(const EvalOptions& o, const ModelInfo& info)
      : context_(o.detector_context), crop_to_box_(o.front_end.type != proxy::FrontEndType::kFiles) {
    encoding_ = info.encoding;
    front_end_ = proxy::make_front_end(o.front_end, encoding_);
  }
  // The proxy of the person in `image_path` whose tight square box of side
  // `tight_side` is centred at (cx, cy) (photo pixels). The front end sees only
  // the square of side tight_side x detector_context around it, so it selects
  // that person among several; that square is cut at the photo's own
  // resolution (zero outside the photo), capped at 1024 px a side.
  // The files front end reads keypoints and masks given in the photo's own
  // pixels, one person per image: it gets the whole photo.
  encoding::Proxy make(const std::string& image_path, double cx, double cy, double tight_side) {
    const cv::Mat photo = io::load_image_rgb(image_path);
    cv::Mat view = photo;
    if (crop_to_box_) {
      const double side = std::max(1.0, tight_side * context_);
      const int px = int(std::clamp(std::round(side), 32.0, 1024.0));
      view = encoding::warp_crop(photo, encoding::square_crop(cx, cy, side, px));
    }
    try {
      return front_end_->process(view, image_path).proxy;
    } catch (const proxy::NoPersonError& e) {
      failures_.push_back(e.what());
      spdlog::warn("eval: {} (scored with an empty proxy)", e.what());
      encoding::Proxy empty;
      empty.resolution = encoding_.resolution;
      empty.data.assign(size_t(encoding::kNumChannels) * encoding_.resolution * encoding_.resolution,
                        0.f);
      return empty;
    }
  }
  const std::vector<std::string>& failures() const { return failures_; }
  std::string describe() const { return front_end_->describe(); }

 private:
  double context_;
  bool crop_to_box_;
  encoding::ProxyEncoding encoding_;
  std::unique_ptr<proxy::ProxyFrontEnd> front_end_;
  std::vector<std::string> failures_;
};

// results.json / results.md lines naming the input protocol.
io::Json protocol_json(const EvalOptions& o, const DetectorProxies* det) {
  io::Json j;
  j["proxies"] = std::string(enum_name(o.proxies));
  if (det) {
    j["front_end"] = det->describe();
    j["detector_context"] = o.detector_context;
    io::Json::Array f;
    for (const auto& m : det->failures()) f.emplace_back(m);
    j["detector_failures"] = io::Json(std::move(f));
  }
  return j;
}

void write_text(const std::string& path, const std::string& text) { write_file_atomic(path, text); }

io::Json model_json(const Context& c) {
  const auto& info = c.predictor->info();
  io::Json m;
  m["file"] = c.predictor->model().path;
  m["kind"] = c.predictor->model().kind;
  m["step"] = info.step;
  m["resolution"] = info.encoding.resolution;
  m["encoder_width"] = c.predictor->network_options().encoder.width;
  m["body_model"] = c.body_model_path;
  m["device"] = c.device.str();
  m["ground_truth"] = std::string(enum_name(ground_truth_gender(c.o)));
  return m;
}

std::string model_md(const Context& c) {
  const auto& info = c.predictor->info();
  return fmt::format(
      "Model: `{}` ({}, step {}, {}² proxies, encoder width {}); body model `{}`; "
      "ground truth: {}.\n\n",
      c.predictor->model().path, c.predictor->model().kind, info.step, info.encoding.resolution,
      c.predictor->network_options().encoder.width, c.body_model_path,
      ground_truth_gender(c.o) == GroundTruthGender::kGendered
          ? str_cat("gendered (", c.o.body_model_male, ", ", c.o.body_model_female, ")")
          : str_cat("neutral (", c.body_model_path, ")"));
}

// ---------------------------------------------------------------------------
// Synthetic set (Table 1 + calibration)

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

EvalResult evaluate_synthetic(Context& c) {
  const EvalOptions& o = c.o;
  const std::string root = o.data_root.empty() ? kDefaultSyntheticRoot : o.data_root;
  const int NB = c.predictor->info().num_betas;
  if (!fs::exists(root + "/meta.json")) {
    spdlog::info("synthetic set: {} not found, generating it ({} bodies)", root,
                 o.synthetic.num_bodies);
    SyntheticSetOptions so = o.synthetic;
    so.synth.num_betas = NB;
    auto body = load_body(c.body_model_path, NB, "body_model");
    write_synthetic_set(root, so, body, c.body_model_path);
  }
  const SyntheticSet set = load_synthetic_set(root);
  auto& body = c.predictor->body();
  MSHAPE_CHECK(set.num_vertices == 0 || set.num_vertices == body->num_vertices(), root,
               "/meta.json: the set was made with a ", set.num_vertices,
               "-vertex body model but body_model has ", body->num_vertices(),
               " vertices; regenerate it (delete the folder) or pass its body model");
  MSHAPE_CHECK(set.betas.size(1) == NB, root, "/labels.npz: betas have ", set.betas.size(1),
               " components but the network predicts ", NB);
  const int64_t M =
      o.max_samples > 0 ? std::min<int64_t>(o.max_samples, set.num_bodies) : set.num_bodies;
  const int64_t N = M * kNumViews;
  const encoding::ProxyEncoding po = c.predictor->info().encoding;

  const char* variant_key[2] = {"clean", "corrupted"};
  // errors[variant][group kind][method] per group, in group order.
  std::map<std::string, std::vector<double>> err[2];
  std::vector<double> single_err[2];
  io::Json calib;
  std::vector<io::PlotSeries> rel_series, sorted;
  const auto levels = o.calibration_levels.empty() ? eval::default_levels() : o.calibration_levels;
  std::string csv =
      "image,body,view,variant,pve_t_sc_mm,quadruplet_pc_pve_t_sc_mm,"
      "quadruplet_mean_pve_t_sc_mm,shape_std_mean,pose_std_mean,mpjpe_sc_mm,pa_mpjpe_mm,"
      "orient_err_deg\n";
  io::Json coverage_rows = io::Json::Array{};
  io::Json component_rows = io::Json::Array{};
  io::Json pose_rows = io::Json::Array{};
  // The trivial baseline for scale: always predicting the mean shape (β = 0),
  // PVE-T-SC per body; it does not depend on the input (same for both variants).
  std::vector<double> mean_shape_err;
  {
    const auto beta_true = set.betas.slice(0, 0, M);
    for (int64_t i = 0; i < M; i += kChunk) {
      const int64_t n = std::min<int64_t>(kChunk, M - i);
      const auto tt = c.predictor->tpose_vertices(beta_true.slice(0, i, i + n));
      const auto tz = c.predictor->tpose_vertices(torch::zeros({n, NB}, torch::kFloat));
      const auto ei = to_vec(eval::error_sc(tz, tt) * 1000.0);
      mean_shape_err.insert(mean_shape_err.end(), ei.begin(), ei.end());
    }
  }

  io::Json refine_json;
  for (int variant = 0; variant < 2; ++variant) {
    Distributions d;
    {
      std::vector<Distributions> parts;
      ProgressBar bar(N, std::string(o.refine ? "predict + refine " : "predict ") +
                             variant_key[variant]);
      const int64_t pc = proxy_chunk(po.resolution);
      std::map<std::string, int64_t> status_counts;
      double refine_seconds = 0;
      for (int64_t i = 0; i < N; i += pc) {
        const int64_t n = std::min(pc, N - i);
        const auto proxies = make_synthetic_proxies(set, variant, i, n, po);
        auto dist = c.predictor->predict_distributions(proxies);
        if (o.refine) {
          // Each image its own group; the proxy's heatmap maxima and
          // silhouette are the evidence (what the front end would give).
          std::vector<refine::Target> targets;
          std::vector<int64_t> group_of;
          for (int64_t k = 0; k < n; ++k) {
            targets.push_back(refine::target_from_tensor(proxies[k].contiguous()));
            group_of.push_back(k);
          }
          auto rr = refine::refine_group(*body, dist, targets, group_of, o.refinement);
          for (const auto& rep : rr.images) ++status_counts[refine::status_name(rep.status)];
          refine_seconds += rr.seconds;
          dist = std::move(rr.refined);
        }
        parts.push_back(std::move(dist));
        bar.tick(n);
      }
      if (o.refine) {
        io::Json rj;
        for (const auto& [k, v] : status_counts) rj["status_counts"][k] = v;
        rj["seconds"] = refine_seconds;
        rj["seconds_per_image"] = refine_seconds / double(N);
        refine_json[variant_key[variant]] = rj;
      }
      bar.finish();
      auto cat = [&](at::Tensor Distributions::*f) {
        std::vector<torch::Tensor> ts;
        for (auto& p : parts) ts.push_back(p.*f);
        return torch::cat(ts, 0);
      };
      d.shape_mean = cat(&Distributions::shape_mean);
      d.shape_var = cat(&Distributions::shape_var);
      d.pose_mean = cat(&Distributions::pose_mean);
      d.pose_var = cat(&Distributions::pose_var);
      d.global_orient = cat(&Distributions::global_orient);
    }
    const auto mu = d.shape_mean.view({M, kNumViews, NB});
    const auto var = d.shape_var.view({M, kNumViews, NB});
    const auto beta_true = set.betas.slice(0, 0, M);
    std::vector<double> quad_pc_of_body, quad_mean_of_body;
    torch::Tensor pc_quad_mean = torch::empty({M, NB}, torch::kFloat),
                  pc_quad_var = torch::empty({M, NB}, torch::kFloat);
    // Combined shapes of every group kind and method, then PVE-T-SC in chunks.
    for (const GroupSpec& spec : synthetic_groups()) {
      for (const char* method : {"pc", "mean"}) {
        if (std::string(spec.key) == "single" && std::string(method) == "mean") continue;
        std::vector<torch::Tensor> shapes;
        std::vector<int64_t> body_of;
        for (int64_t b = 0; b < M; ++b) {
          for (const auto& g : spec.groups) {
            const auto idx = torch::tensor(std::vector<int64_t>(g.begin(), g.end()), torch::kInt64);
            const auto m = mu[b].index_select(0, idx), v = var[b].index_select(0, idx);
            const auto comb = std::string(method) == "pc"
                                  ? model::combine_product_of_gaussians(m, v)
                                  : model::combine_mean(m, v);
            shapes.push_back(comb.mean.to(torch::kFloat));
            body_of.push_back(b);
            if (std::string(spec.key) == "quadruplets" && std::string(method) == "pc") {
              pc_quad_mean[b].copy_(comb.mean);
              pc_quad_var[b].copy_(comb.var);
            }
          }
        }
        const auto pred = torch::stack(shapes);
        const auto bodies = torch::tensor(body_of, torch::kInt64);
        std::vector<double> e;
        for (int64_t i = 0; i < pred.size(0); i += kChunk) {
          const int64_t n = std::min<int64_t>(kChunk, pred.size(0) - i);
          const auto tp = c.predictor->tpose_vertices(pred.slice(0, i, i + n));
          const auto tt =
              c.predictor->tpose_vertices(beta_true.index_select(0, bodies.slice(0, i, i + n)));
          const auto ei = to_vec(eval::error_sc(tp, tt) * 1000.0);
          e.insert(e.end(), ei.begin(), ei.end());
        }
        err[variant][std::string(spec.key) + "/" + method] = e;
      }
    }
    single_err[variant] = err[variant]["single/pc"];
    err[variant]["mean_shape/-"] = mean_shape_err;

    // Pose of single images (as the field measures it; trainer.h "Validation"):
    // MPJPE-SC and PA-MPJPE over the body model's 24 posed joints (predicted
    // β, θ, γ against the true ones), and the geodesic angle between the
    // predicted and true global rotation (body frame; the camera flip cancels).
    std::vector<double> mpjpe_sc, pa_mpjpe, orient_deg;
    {
      torch::NoGradGuard no_grad;
      const auto pose_true = set.poses.slice(0, 0, M).reshape({N, 72});
      const auto beta_img = beta_true.repeat_interleave(kNumViews, 0);
      for (int64_t i = 0; i < N; i += kChunk) {
        const int64_t n = std::min<int64_t>(kChunk, N - i);
        const auto dev = [&](const torch::Tensor& x) {
          return x.slice(0, i, i + n).to(c.device, torch::kFloat).contiguous();
        };
        const auto pt = pose_true.slice(0, i, i + n);
        const auto jp =
            body->forward_joints(dev(d.shape_mean), dev(d.pose_mean), dev(d.global_orient)).joints;
        const auto jt =
            body->forward_joints(dev(beta_img),
                                 pt.slice(1, 3).to(c.device, torch::kFloat).contiguous(),
                                 pt.slice(1, 0, 3).to(c.device, torch::kFloat).contiguous())
                .joints;
        const auto e_sc = to_vec(eval::error_sc(jp, jt).cpu() * 1000.0);
        const auto e_pa = to_vec(eval::error_pa(jp, jt).cpu() * 1000.0);
        const auto r_pred =
            geometry::axis_angle_to_matrix(d.global_orient.slice(0, i, i + n).to(torch::kFloat64));
        const auto r_true = geometry::axis_angle_to_matrix(pt.slice(1, 0, 3).to(torch::kFloat64));
        const auto e_or = to_vec(eval::rotation_geodesic_error(r_pred, r_true) * (180.0 / M_PI));
        mpjpe_sc.insert(mpjpe_sc.end(), e_sc.begin(), e_sc.end());
        pa_mpjpe.insert(pa_mpjpe.end(), e_pa.begin(), e_pa.end());
        orient_deg.insert(orient_deg.end(), e_or.begin(), e_or.end());
      }
      io::Json r;
      r["variant"] = variant_key[variant];
      r["num_images"] = N;
      r["mpjpe_sc_mm"] = num_or_null(mean_of(mpjpe_sc));
      r["pa_mpjpe_mm"] = num_or_null(mean_of(pa_mpjpe));
      r["orient_median_deg"] = num_or_null(median_of(orient_deg));
      r["orient_mean_deg"] = num_or_null(mean_of(orient_deg));
      pose_rows.push_back(r);
    }

    // Calibration (beyond the paper).
    const auto z_beta =
        eval::abs_z_scores(beta_true.repeat_interleave(kNumViews, 0), d.shape_mean, d.shape_var);
    const auto theta_true = set.poses.slice(0, 0, M).reshape({N, 72}).slice(1, 3);
    const auto z_theta = eval::abs_z_scores(theta_true, d.pose_mean, d.pose_var);
    const auto z_pc = eval::abs_z_scores(beta_true, pc_quad_mean, pc_quad_var);
    struct Item {
      const char* key;
      const char* label;
      const char* plot_label;  // ASCII: the plot's Hershey font has no Greek letters
      torch::Tensor z;
    };
    for (const Item& it :
         {Item{"shape", "shape β (single)", "beta", z_beta},
          Item{"pose", "body pose θ (single)", "theta", z_theta},
          Item{"shape_pc_quadruplets", "shape β (PC, quadruplets)", "beta PC x4", z_pc}}) {
      const auto curve = eval::reliability_curve(it.z, levels);
      io::Json r;
      r["group"] = it.key;
      r["label"] = it.label;
      r["variant"] = variant_key[variant];
      r["within_1sigma"] = eval::coverage(it.z, 1.0);
      r["within_2sigma"] = eval::coverage(it.z, 2.0);
      r["mean_abs_gap"] = curve.mean_abs_gap();
      r["expected"] = io::Json::Array(curve.expected.begin(), curve.expected.end());
      r["observed"] = io::Json::Array(curve.observed.begin(), curve.observed.end());
      coverage_rows.push_back(r);
      rel_series.push_back({std::string(it.plot_label) + ", " + variant_key[variant],
                            curve.expected, curve.observed});
    }

    // Per component of β (beyond the paper): which shape directions the proxies
    // reveal. R² = 1 − MSE / variance of the true β over the set (0: no better
    // than predicting the set's mean β, 1: exact).
    {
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
        io::Json r;
        r["variant"] = variant_key[variant];
        r["component"] = int64_t(k + 1);
        r["true_std"] = std::sqrt(vt);
        r["rmse_single"] = std::sqrt(mse1[k].item<double>());
        r["r2_single"] = r2(mse1);
        r["mean_sigma_single"] = sig[k].item<double>();
        r["rmse_pc_quadruplets"] = std::sqrt(mse4[k].item<double>());
        r["r2_pc_quadruplets"] = r2(mse4);
        component_rows.push_back(r);
      }
    }

    // Per-image CSV rows.
    const auto& qpc = err[variant]["quadruplets/pc"];
    const auto& qmean = err[variant]["quadruplets/mean"];
    const auto sstd = to_vec(d.shape_var.sqrt().mean(1));
    const auto pstd = to_vec(d.pose_var.sqrt().mean(1));
    for (int64_t i = 0; i < N; ++i) {
      const int64_t b = i / kNumViews;
      csv +=
          fmt::format("{},{},{},{},{:.3f},{:.3f},{:.3f},{:.5f},{:.5f},{:.3f},{:.3f},{:.3f}\n", i, b,
                      kViewNames[i % kNumViews], variant_key[variant], single_err[variant][i],
                      qpc[b], qmean[b], sstd[i], pstd[i], mpjpe_sc[i], pa_mpjpe[i], orient_deg[i]);
    }
    sorted.push_back(
        sorted_series(std::string("single, ") + variant_key[variant], single_err[variant]));
    sorted.push_back(sorted_series(std::string("Mean x4, ") + variant_key[variant], qmean));
    sorted.push_back(sorted_series(std::string("PC x4, ") + variant_key[variant], qpc));
  }

  // Table 1 in the paper's layout.
  const io::Json paper = paper_figures().at("synthetic");
  struct Row {
    const char* groups;
    const char* method;
    std::string key;
  };
  const std::vector<Row> rows = {
      {"Single-Input", "Ours", "single/pc"},
      {"Quadruplets: front + L/R side + back", "Ours + Mean", "quadruplets/mean"},
      {"Quadruplets: front + L/R side + back", "Ours + PC", "quadruplets/pc"},
      {"Pairs: front + L side or back + R side", "Ours + PC", "pairs_front_left_back_right/pc"},
      {"Pairs: front + L side or back + R side", "Ours + Mean", "pairs_front_left_back_right/mean"},
      {"Pairs: front + back or L + R side", "Ours + PC", "pairs_front_back_left_right/pc"},
      {"Pairs: front + back or L + R side", "Ours + Mean", "pairs_front_back_left_right/mean"},
      {"Any (for scale)", "Always the mean shape (β = 0)", "mean_shape/-"},
  };
  io::Json table = io::Json::Array{};
  std::string md = "# Synthetic evaluation set (paper Table 1)\n\n" + model_md(c);
  md += fmt::format(
      "Set: `{}`, {} bodies x 4 views (front, back, left, right), {}² stored, "
      "proxies rebuilt at {}².\n\n",
      root, M, set.resolution, po.resolution);
  if (o.refine)
    md += "Every prediction **refined** at test time (`refine=true`, refine/refine.h) against "
          "its proxy's heatmap maxima and silhouette before scoring.\n\n";
  md += "PVE-T-SC (mm), lower is better; paper figures beside ours.\n\n";
  md +=
      "| Input groups | Method | Clean (ours) | Clean (paper) | Corrupted (ours) | Corrupted "
      "(paper) |\n|---|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    const double cl = mean_of(err[0][r.key]), co = mean_of(err[1][r.key]);
    const double pcl = paper.contains(r.key) ? paper.at(r.key).at("clean").as_number() : NAN;
    const double pco = paper.contains(r.key) ? paper.at(r.key).at("corrupted").as_number() : NAN;
    io::Json j;
    j["input_groups"] = r.groups;
    j["method"] = r.method;
    j["key"] = r.key;
    j["clean"] = num_or_null(cl);
    j["corrupted"] = num_or_null(co);
    j["paper_clean"] = num_or_null(pcl);
    j["paper_corrupted"] = num_or_null(pco);
    j["num_groups"] = int64_t(err[0][r.key].size());
    table.push_back(j);
    md += fmt::format("| {} | {} | {} | {} | {} | {} |\n", r.groups, r.method, mm(cl), mm(pcl),
                      mm(co), mm(pco));
  }
  md +=
      "\n## Pose, single images\n\n"
      "Mean prediction against the truth: MPJPE-SC and PA-MPJPE over the body model's 24 posed "
      "joints (mm), and the geodesic angle between the predicted and true global rotation "
      "(degrees).\n\n"
      "| Input | MPJPE-SC (mm) | PA-MPJPE (mm) | orientation median (°) | orientation mean (°) "
      "|\n|---|---|---|---|---|\n";
  for (size_t i = 0; i < pose_rows.size(); ++i) {
    const io::Json& r = pose_rows.at(i);
    const auto num = [&](const char* k) {
      return r.at(k).is_null() ? std::nan("") : r.at(k).as_number();
    };
    md += fmt::format("| {} | {} | {} | {} | {} |\n", r.at("variant").as_string(),
                      mm(num("mpjpe_sc_mm")), mm(num("pa_mpjpe_mm")), mm(num("orient_median_deg")),
                      mm(num("orient_mean_deg")));
  }
  md +=
      "\n## Calibration of the predicted Gaussians (beyond the paper)\n\n"
      "Fraction of true parameters inside the predicted central intervals μ ± σ and μ ± 2σ "
      "(ideal 68.3 % and 95.4 %); gap = mean |observed − nominal| over the reliability "
      "diagram's levels (reliability.png).\n\n"
      "| Parameters | Input | within 1σ | within 2σ | mean gap |\n|---|---|---|---|---|\n";
  for (size_t i = 0; i < coverage_rows.size(); ++i) {
    const io::Json& r = coverage_rows.at(i);
    md += fmt::format("| {} | {} | {} | {} | {:.3f} |\n", r.at("label").as_string(),
                      r.at("variant").as_string(), pct(r.at("within_1sigma").as_number()),
                      pct(r.at("within_2sigma").as_number()), r.at("mean_abs_gap").as_number());
  }
  md +=
      "\n## Shape components (beyond the paper)\n\n"
      "Per component of β: spread of the true values over the set, error of the single-image "
      "mean and of the PC quadruplet mean, R² = 1 − MSE / variance (0: no better than the "
      "set's mean β), and the mean predicted σ.\n\n"
      "| Input | β | true σ | RMSE single | R² single | mean σ single | RMSE PC x4 | R² PC x4 "
      "|\n|---|---|---|---|---|---|---|---|\n";
  const auto f2 = [](const io::Json& x) {
    return x.is_null() ? std::string("–") : fmt::format("{:.2f}", x.as_number());
  };
  for (size_t i = 0; i < component_rows.size(); ++i) {
    const io::Json& r = component_rows.at(i);
    md += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} |\n", r.at("variant").as_string(),
                      r.at("component").as_int(), f2(r.at("true_std")), f2(r.at("rmse_single")),
                      f2(r.at("r2_single")), f2(r.at("mean_sigma_single")),
                      f2(r.at("rmse_pc_quadruplets")), f2(r.at("r2_pc_quadruplets")));
  }
  md +=
      "\nFiles: per_sample.csv (per image), groups.csv (per group), sorted_errors.png, "
      "reliability.png, config.yaml.\n";

  std::string gcsv = "variant,groups,method,group,pve_t_sc_mm\n";
  for (int variant = 0; variant < 2; ++variant)
    for (const auto& kv : err[variant]) {
      const auto slash = kv.first.find('/');
      for (size_t g = 0; g < kv.second.size(); ++g)
        gcsv += fmt::format("{},{},{},{},{:.3f}\n", variant_key[variant], kv.first.substr(0, slash),
                            kv.first.substr(slash + 1), g, kv.second[g]);
    }
  write_text(c.out + "/groups.csv", gcsv);
  write_text(c.out + "/per_sample.csv", csv);
  io::PlotOptions sp;
  sp.title = "synthetic set: sorted per-sample PVE-T-SC";
  sp.x_label = "fraction of samples";
  sp.y_label = "PVE-T-SC (mm)";
  io::save_line_plot(c.out + "/sorted_errors.png", sorted, sp);
  io::PlotSeries ideal{"ideal", {0.0, 1.0}, {0.0, 1.0}};
  rel_series.insert(rel_series.begin(), ideal);
  io::PlotOptions rp;
  rp.title = "reliability of the predicted Gaussians (synthetic set)";
  rp.x_label = "nominal coverage of mu +- k sigma";
  rp.y_label = "observed coverage";
  io::save_line_plot(c.out + "/reliability.png", rel_series, rp);

  EvalResult res;
  res.results["dataset"] = "synthetic";
  res.results["data_root"] = root;
  res.results["num_bodies"] = M;
  res.results["model"] = model_json(c);
  res.results["table1_pve_t_sc_mm"] = table;
  res.results["calibration"] = coverage_rows;
  res.results["shape_components"] = component_rows;
  res.results["pose_single"] = pose_rows;
  if (o.refine) res.results["refinement"] = refine_json;
  res.markdown = md;
  return res;
}

// ---------------------------------------------------------------------------
// SSP-3D (Tables 2 and 4)

EvalResult evaluate_ssp3d(Context& c) {
  const EvalOptions& o = c.o;
  data::Ssp3dOptions so;
  so.root = o.data_root;
  so.grouping = o.ssp3d.grouping;
  const data::Ssp3dDataset d = data::load_ssp3d(so);
  const int64_t N = o.max_samples > 0 ? std::min(o.max_samples, d.size()) : d.size();
  const int NB = c.predictor->info().num_betas;
  MSHAPE_CHECK(NB <= d.shapes.size(1), "ssp3d: the network predicts ", NB, " betas, labels have ",
               d.shapes.size(1));
  const encoding::ProxyEncoding po = c.predictor->info().encoding;
  encoding::ProxyInputOptions input;
  input.bbox_scale = o.ssp3d.bbox_scale;
  input.joint_threshold = o.ssp3d.joint_threshold;
  GroundTruthBodies gt(o, c.body_model_path, NB, c.device);
  std::optional<DetectorProxies> det;
  if (o.proxies == EvalProxies::kDetector) det.emplace(o, c.predictor->info());
  // bbox_centres are stored (row, col); the tight box side is bbox_whs.
  auto proxy_of = [&](int64_t k) {
    if (!det) return data::ssp3d_proxy(d, k, po, input);
    const auto ctr = d.bbox_centres[k];
    return det->make(d.image_path(k), ctr[1].item<double>(), ctr[0].item<double>(),
                     d.bbox_whs[k].item<double>());
  };

  std::vector<Distributions> parts;
  std::vector<double> single, pve_pa;
  torch::Tensor gt_tpose;  // [N,V,3] (SSP-3D is small: 311 x V)
  {
    ProgressBar bar(N, "ssp3d");
    std::vector<torch::Tensor> gts;
    const int64_t pc = proxy_chunk(po.resolution);
    for (int64_t i = 0; i < N; i += pc) {
      const int64_t n = std::min(pc, N - i);
      std::vector<encoding::Proxy> proxies;
      for (int64_t k = i; k < i + n; ++k) proxies.push_back(proxy_of(k));
      Distributions p = c.predictor->predict_distributions(encoding::stack_proxies(proxies));
      const std::vector<char> g(d.genders.begin() + i, d.genders.begin() + i + n);
      const auto betas = d.shapes.slice(0, i, i + n).slice(1, 0, NB);
      const auto tt = gt.tpose(betas, g);
      const auto tp = c.predictor->tpose_vertices(p.shape_mean);
      const auto e1 = to_vec(eval::error_sc(tp, tt) * 1000.0);
      single.insert(single.end(), e1.begin(), e1.end());
      // PVE-PA of the posed prediction (supplementary Table 6).
      const auto vp = c.predictor->posed_vertices(p.shape_mean, p.pose_mean,
                                                  camera_frame_orient(p.global_orient));
      const auto vt = gt.posed(betas, d.poses.slice(0, i, i + n), g);
      const auto e2 = to_vec(eval::error_pa(vp, vt) * 1000.0);
      pve_pa.insert(pve_pa.end(), e2.begin(), e2.end());
      gts.push_back(tt);
      parts.push_back(p);
      bar.tick(n);
    }
    bar.finish();
    gt_tpose = torch::cat(gts, 0);
  }
  std::vector<torch::Tensor> ms, vs;
  for (auto& p : parts) {
    ms.push_back(p.shape_mean);
    vs.push_back(p.shape_var);
  }
  const auto mu = torch::cat(ms, 0), var = torch::cat(vs, 0);
  std::vector<int> subject(d.subject.begin(), d.subject.begin() + N);

  // Per N and method: per-image error (its group's shape), averaged over shuffles.
  struct Cell {
    std::vector<double> per_shuffle_image_mean, per_shuffle_group_mean;
    std::vector<double> first_shuffle_per_image;
  };
  std::map<std::pair<int, std::string>, Cell> cells;
  std::string gcsv = "shuffle_seed,max_group_size,method,group,subject,size,pve_t_sc_mm\n";
  for (int s = 0; s < o.ssp3d.num_shuffles; ++s) {
    const uint64_t seed = o.ssp3d.group_seed + uint64_t(s);
    for (int G : o.ssp3d.group_sizes) {
      const auto groups = data::make_eval_groups(subject, G, seed);
      for (const char* method : {"pc", "mean"}) {
        std::vector<torch::Tensor> shapes, targets;
        for (const auto& g : groups) {
          const auto idx = torch::tensor(g.indices, torch::kInt64);
          const auto comb =
              std::string(method) == "pc"
                  ? model::combine_product_of_gaussians(mu.index_select(0, idx),
                                                        var.index_select(0, idx))
                  : model::combine_mean(mu.index_select(0, idx), var.index_select(0, idx));
          shapes.push_back(comb.mean.to(torch::kFloat));
          targets.push_back(gt_tpose[g.indices[0]]);
        }
        std::vector<double> ge;
        const auto pred = torch::stack(shapes), tgt = torch::stack(targets);
        for (int64_t i = 0; i < pred.size(0); i += kChunk) {
          const int64_t n = std::min<int64_t>(kChunk, pred.size(0) - i);
          const auto e = to_vec(eval::error_sc(c.predictor->tpose_vertices(pred.slice(0, i, i + n)),
                                               tgt.slice(0, i, i + n)) *
                                1000.0);
          ge.insert(ge.end(), e.begin(), e.end());
        }
        std::vector<double> per_image(size_t(N), 0.0);
        for (size_t k = 0; k < groups.size(); ++k) {
          for (int64_t idx : groups[k].indices) per_image[size_t(idx)] = ge[k];
          gcsv += fmt::format("{},{},{},{},{},{},{:.3f}\n", seed, G, method, k, groups[k].subject,
                              groups[k].indices.size(), ge[k]);
        }
        Cell& cell = cells[{G, method}];
        cell.per_shuffle_image_mean.push_back(mean_of(per_image));
        cell.per_shuffle_group_mean.push_back(mean_of(ge));
        if (s == 0) cell.first_shuffle_per_image = per_image;
      }
    }
  }

  const io::Json paper = paper_figures().at("ssp3d");
  std::string md = "# SSP-3D (paper Tables 2 and 4)\n\n" + model_md(c);
  const std::string inputs =
      det ? fmt::format("**proxies = detector** (the paper's protocol): {} on the images, the "
                        "labelled person picked by the dataset's box (x {} context); {} of {} "
                        "images without a detected person, scored with an empty proxy",
                        det->describe(), o.detector_context, det->failures().size(), N)
          : std::string("**proxies = dataset**: the dataset's silhouettes and joints2D (the "
                        "paper's \"GT\" inputs of supplementary Table 6; its headline figures use "
                        "predicted inputs)");
  md += fmt::format(
      "Data: `{}`, {} images of {} subjects; {}; groups of at most N images per subject after a "
      "seeded shuffle (seed {}, {} shuffle(s)); each image is scored with its group's shape.\n\n",
      o.data_root, N, d.num_subjects, inputs, o.ssp3d.group_seed, o.ssp3d.num_shuffles);
  md +=
      "PVE-T-SC (mm):\n\n| Max. input group size | Method | Ours | Paper (predicted inputs) "
      "|\n|---|---|---|---|\n";
  io::Json table = io::Json::Array{};
  auto std_of = [](const std::vector<double>& v) {
    if (v.size() < 2) return 0.0;
    const double m = mean_of(v);
    double s = 0;
    for (double x : v) s += (x - m) * (x - m);
    return std::sqrt(s / double(v.size() - 1));
  };
  for (int G : o.ssp3d.group_sizes) {
    for (const char* method : {"mean", "pc"}) {
      if (G == 1 && std::string(method) == "mean") continue;
      const Cell& cell = cells[{G, method}];
      const double ours = mean_of(cell.per_shuffle_image_mean);
      const std::string pk = std::to_string(G) + "/" + method;
      const double pap = paper.contains(pk) ? paper.at(pk).as_number() : NAN;
      io::Json j;
      j["max_group_size"] = G;
      j["method"] = method;
      j["pve_t_sc_mm"] = num_or_null(ours);
      j["pve_t_sc_mm_std_over_shuffles"] = std_of(cell.per_shuffle_image_mean);
      j["pve_t_sc_mm_group_mean"] = num_or_null(mean_of(cell.per_shuffle_group_mean));
      j["paper"] = num_or_null(pap);
      table.push_back(j);
      const std::string label =
          G == 1 ? "Ours" : std::string("Ours + ") + (std::string(method) == "pc" ? "PC" : "Mean");
      md += fmt::format("| {} | {} | {}{} | {} |\n", G, label, mm(ours),
                        o.ssp3d.num_shuffles > 1
                            ? fmt::format(" ± {:.1f}", std_of(cell.per_shuffle_image_mean))
                            : std::string(),
                        mm(pap));
    }
  }
  const double pa = mean_of(pve_pa), sg = mean_of(single);
  md += fmt::format(
      "\nSingle image, {} proxies: PVE-T-SC {} mm, PVE-PA {} mm (paper with the dataset's "
      "silhouettes and joints, supplementary Table 6: {} and {}).\n",
      enum_name(o.proxies), mm(sg), mm(pa), mm(paper.at("gt_inputs/pve_t_sc").as_number()),
      mm(paper.at("gt_inputs/pve_pa").as_number()));
  md +=
      "STRAPS (paper Table 4): 15.9 single, 14.4 with Mean over groups of 5.\n\nFiles: "
      "per_sample.csv, groups.csv, sorted_errors.png, config.yaml.\n";

  const int Gmax = o.ssp3d.group_sizes.empty()
                       ? 1
                       : *std::max_element(o.ssp3d.group_sizes.begin(), o.ssp3d.group_sizes.end());
  std::string csv = fmt::format(
      "index,fname,subject,gender,pve_t_sc_single_mm,pve_pa_single_mm,pve_t_sc_pc_n{0}_mm,"
      "pve_t_sc_mean_n{0}_mm\n",
      Gmax);
  const auto& pcN = cells[{Gmax, "pc"}].first_shuffle_per_image;
  const auto& meanN = cells[{Gmax, "mean"}].first_shuffle_per_image;
  for (int64_t i = 0; i < N; ++i)
    csv += fmt::format("{},{},{},{},{:.3f},{:.3f},{:.3f},{:.3f}\n", i, d.fnames[i], d.subject[i],
                       d.genders[i], single[i], pve_pa[i], pcN.empty() ? NAN : pcN[i],
                       meanN.empty() ? NAN : meanN[i]);
  write_text(c.out + "/per_sample.csv", csv);
  write_text(c.out + "/groups.csv", gcsv);
  io::PlotOptions sp;
  sp.title = "SSP-3D: sorted per-sample PVE-T-SC";
  sp.x_label = "fraction of samples";
  sp.y_label = "PVE-T-SC (mm)";
  std::vector<io::PlotSeries> series = {sorted_series("single", single)};
  if (!meanN.empty()) series.push_back(sorted_series(fmt::format("Mean, N <= {}", Gmax), meanN));
  if (!pcN.empty()) series.push_back(sorted_series(fmt::format("PC, N <= {}", Gmax), pcN));
  io::save_line_plot(c.out + "/sorted_errors.png", series, sp);

  EvalResult res;
  res.results["dataset"] = "ssp3d";
  res.results["data_root"] = o.data_root;
  res.results["protocol"] = protocol_json(o, det ? &*det : nullptr);
  res.results["num_images"] = N;
  res.results["num_subjects"] = d.num_subjects;
  res.results["model"] = model_json(c);
  res.results["table2_pve_t_sc_mm"] = table;
  res.results["single_pve_t_sc_mm"] = num_or_null(sg);
  res.results["single_pve_pa_mm"] = num_or_null(pa);
  res.markdown = md;
  return res;
}

// ---------------------------------------------------------------------------
// 3DPW (Table 5)

// Translation t (camera frame) that puts `joints` [17,3] (camera-frame
// orientation, no translation) onto the 2D joints uv (crop pixels) under a
// pinhole camera (f, principal point c): linear least squares of
// f (X + tx) − (u − c)(Z + tz) = 0 and likewise for y (SPIN's
// estimate_translation). Fewer than 3 usable joints: the body's centre on the
// optical axis at the depth where its height fills 80 % of the crop.
void fit_translation(const float* joints, const float* uv, const uint8_t* use, double f, double cc,
                     int R, double out[3]) {
  double A[3][3] = {{0}}, bvec[3] = {0};
  int used = 0;
  for (int k = 0; k < data::kNumCoco; ++k) {
    if (!use[k]) continue;
    ++used;
    const double X = joints[3 * k], Y = joints[3 * k + 1], Z = joints[3 * k + 2];
    const double du = uv[2 * k] - cc, dv = uv[2 * k + 1] - cc;
    // rows: [f, 0, -du] t = du Z - f X ;  [0, f, -dv] t = dv Z - f Y
    const double r1[3] = {f, 0, -du}, r2[3] = {0, f, -dv};
    const double b1 = du * Z - f * X, b2 = dv * Z - f * Y;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) A[a][b] += r1[a] * r1[b] + r2[a] * r2[b];
      bvec[a] += r1[a] * b1 + r2[a] * b2;
    }
  }
  if (used >= 3) {
    const auto At = torch::from_blob(&A[0][0], {3, 3}, torch::kFloat64).clone();
    const auto bt = torch::from_blob(bvec, {3, 1}, torch::kFloat64).clone();
    const auto t = torch::linalg_solve(At + 1e-9 * torch::eye(3, torch::kFloat64), bt);
    for (int k = 0; k < 3; ++k) out[k] = t[k][0].item<double>();
    if (out[2] > 0.1) return;
  }
  double lo = 1e9, hi = -1e9, mx = 0, my = 0;
  for (int k = 0; k < data::kNumCoco; ++k) {
    lo = std::min(lo, double(joints[3 * k + 1]));
    hi = std::max(hi, double(joints[3 * k + 1]));
    mx += joints[3 * k] / double(data::kNumCoco);
    my += joints[3 * k + 1] / double(data::kNumCoco);
  }
  out[0] = -mx;
  out[1] = -my;
  out[2] = f * std::max(0.5, hi - lo) / (0.8 * R);
}

EvalResult evaluate_pw3d(Context& c) {
  const EvalOptions& o = c.o;
  auto& body = c.predictor->body();
  const at::Tensor regressor = data::load_h36m_regressor(o.pw3d.regressor, body->num_vertices());
  data::Pw3dOptions po3;
  po3.image_root = o.data_root;
  po3.npz_path = o.pw3d.npz;
  const bool detector = o.proxies == EvalProxies::kDetector;
  po3.check_files = o.pw3d.check_files || detector;  // the detector reads every image
  po3.joints2d = o.pw3d.joints2d;
  const data::Pw3dDataset d = data::load_pw3d(po3);
  MSHAPE_CHECK(detector || d.joints2d_coco.defined(), d.npz_path,
               ": no 2D joints ('part' or 'openpose', as in SPIN's 3dpw_test.npz); proxies=dataset "
               "needs them: use --set proxies=detector (the paper's protocol) on the images");
  const int64_t N = o.max_samples > 0 ? std::min(o.max_samples, d.size()) : d.size();
  const int NB = c.predictor->info().num_betas;
  const int R = c.predictor->resolution();
  GroundTruthBodies gt(o, c.body_model_path, NB, c.device);
  MSHAPE_CHECK(gt.num_vertices() == body->num_vertices(),
               "3dpw: ground-truth and prediction body models differ in vertex count (",
               gt.num_vertices(), " vs ", body->num_vertices(), ")");
  const encoding::ProxyEncoding po = c.predictor->info().encoding;
  encoding::ProxyInputOptions input;
  input.joint_threshold = o.pw3d.joint_threshold;
  std::optional<DetectorProxies> det;
  if (detector) det.emplace(o, c.predictor->info());
  const double f = o.pw3d.focal_length * R / 224.0;
  // The silhouette is rendered at R·supersample (the camera scaled with it);
  // make_proxy area-averages it to R when supersample > 1.
  const int ss = po.supersample, Rf = R * ss;
  const at::Tensor faces_t = body->faces().to(torch::kCPU).to(torch::kInt).contiguous();
  const int32_t* faces = faces_t.data_ptr<int32_t>();
  const int64_t F = faces_t.size(0);
  render::RasterOptions ropt;
  ropt.store_barycentrics = false;
  const auto regr = regressor.to(torch::kFloat);

  std::vector<double> e_sc, e_pa;
  ProgressBar bar(N, "3dpw");
  const int64_t pc = proxy_chunk(R);
  for (int64_t i = 0; i < N; i += pc) {
    const int64_t n = std::min(pc, N - i);
    const std::vector<char> g(d.genders.begin() + i, d.genders.begin() + i + n);
    const auto betas = d.shape.slice(0, i, i + n).slice(1, 0, NB);
    const auto pose = d.pose.slice(0, i, i + n);
    const auto vt = gt.posed(betas, pose, g).contiguous();  // [n,V,3] camera-frame orientation
    const int64_t V = vt.size(1);
    // COCO joints of the ground truth for the camera fit of the dataset
    // proxies, from the same model (the detector protocol fits no camera).
    torch::Tensor coco;
    if (!det) {
      torch::NoGradGuard no_grad;
      std::vector<torch::Tensor> cs;
      for (int64_t k = 0; k < n; ++k) {
        const auto p = pose.slice(0, k, k + 1).to(c.device, torch::kFloat);
        cs.push_back(gt.model(g[k])
                         ->forward_joints(betas.slice(0, k, k + 1).to(c.device, torch::kFloat),
                                          p.slice(1, 3).contiguous(), p.slice(1, 0, 3).contiguous())
                         .coco_joints.to(torch::kCPU));
      }
      coco = torch::cat(cs, 0).contiguous();
    }
    std::vector<encoding::Proxy> proxies(static_cast<size_t>(n));
    if (det) {
      // SPIN's box side (200·scale) has the 1.2 margin in it: the tight box is / 1.2.
      for (int64_t k = 0; k < n; ++k) {
        const int64_t row = i + k;
        proxies[size_t(k)] =
            det->make(d.image_path(row), d.center[row][0].item<double>(),
                      d.center[row][1].item<double>(), d.box_size[row].item<double>() / 1.2);
      }
    } else {
      render::parallel_for(n, 0, [&](int64_t k) {
        const int64_t row = i + k;
        const encoding::CropTransform crop = data::pw3d_crop(d, row, R);
        const float* j = d.joints2d_coco.data_ptr<float>() + row * data::kNumCoco * 3;
        float j3[data::kNumCoco * 3], uv[data::kNumCoco * 2];  // j3: render-grid pixels
        uint8_t use[data::kNumCoco];
        for (int q = 0; q < data::kNumCoco; ++q) {
          double u, v;
          crop.apply(j[3 * q], j[3 * q + 1], &u, &v);
          j3[3 * q] = float(u * ss);
          j3[3 * q + 1] = float(v * ss);
          j3[3 * q + 2] = j[3 * q + 2];
          uv[2 * q] = float(u);
          uv[2 * q + 1] = float(v);
          use[q] = j[3 * q + 2] >= input.joint_threshold && std::isfinite(u) && std::isfinite(v);
        }
        double t[3];
        fit_translation(coco.data_ptr<float>() + k * data::kNumCoco * 3, uv, use, f, 0.5 * R, R, t);
        std::vector<float> vc(vt.data_ptr<float>() + k * V * 3,
                              vt.data_ptr<float>() + (k + 1) * V * 3);
        for (int64_t q = 0; q < V; ++q)
          for (int a = 0; a < 3; ++a) vc[size_t(q * 3 + a)] += float(t[a]);
        render::Fragments fr;
        render::rasterize(render::Camera::centred(f * ss, Rf, Rf), vc.data(), V, faces, F, ropt,
                          fr);
        cv::Mat sil(Rf, Rf, CV_8UC1);
        for (int p = 0; p < Rf * Rf; ++p) sil.data[p] = fr.face_id[size_t(p)] >= 0 ? 1 : 0;
        proxies[size_t(k)] =
            encoding::make_proxy(sil, j3, encoding::square_crop(0.5 * Rf, 0.5 * Rf, Rf, R), po, input);
      });
    }
    const Distributions p = c.predictor->predict_distributions(encoding::stack_proxies(proxies));
    const auto vp = c.predictor->posed_vertices(p.shape_mean, p.pose_mean,
                                                camera_frame_orient(p.global_orient));
    const auto jp = data::regress_lsp14(vp, regr), jt = data::regress_lsp14(vt, regr);
    const auto a = to_vec(eval::error_sc(jp, jt) * 1000.0),
               b = to_vec(eval::error_pa(jp, jt) * 1000.0);
    e_sc.insert(e_sc.end(), a.begin(), a.end());
    e_pa.insert(e_pa.end(), b.begin(), b.end());
    bar.tick(n);
  }
  bar.finish();

  const io::Json paper = paper_figures().at("3dpw");
  const double sc = mean_of(e_sc), pa = mean_of(e_pa);
  std::string md = "# 3DPW (paper Table 5)\n\n" + model_md(c);
  const std::string inputs =
      det ? fmt::format("**proxies = detector** (the paper's protocol, Table 5): {} on the "
                        "images, the labelled person picked by SPIN's center and scale (x {} "
                        "context); {} of {} images without a detected person, scored with an "
                        "empty proxy",
                        det->describe(), o.detector_context, det->failures().size(), N)
          : fmt::format("**proxies = dataset**: silhouette of the ground-truth mesh rendered with "
                        "a camera fitted to the dataset's 2D joints ({}), heatmaps of those joints "
                        "(the paper's \"GT synthetic\" inputs, supplementary Table 6)",
                        d.joints2d_source);
  md += fmt::format("Data: `{}` ({} samples), H36M regressor `{}`, 14 LSP joints. {}.\n\n",
                    d.npz_path, N, o.pw3d.regressor, inputs);
  md += "| Input | MPJPE-SC (mm) | MPJPE-PA (mm) |\n|---|---|---|\n";
  md += fmt::format("| Ours (this run) | {} | {} |\n", mm(sc), mm(pa));
  md += fmt::format("| Paper, GT synthetic inputs (Table 6) | {} | {} |\n",
                    mm(paper.at("gt_synthetic/mpjpe_sc").as_number()),
                    mm(paper.at("gt_synthetic/mpjpe_pa").as_number()));
  md += fmt::format("| Paper, predicted inputs (Table 5) | {} | {} |\n",
                    mm(paper.at("predicted/mpjpe_sc").as_number()),
                    mm(paper.at("predicted/mpjpe_pa").as_number()));
  md += "\nFiles: per_sample.csv, sorted_errors.png, config.yaml.\n";
  std::string csv = "index,imgname,gender,mpjpe_sc_mm,mpjpe_pa_mm\n";
  for (int64_t i = 0; i < N; ++i)
    csv +=
        fmt::format("{},{},{},{:.3f},{:.3f}\n", i, d.imgnames[i], d.genders[i], e_sc[i], e_pa[i]);
  write_text(c.out + "/per_sample.csv", csv);
  io::PlotOptions sp;
  sp.title = "3DPW: sorted per-sample errors";
  sp.x_label = "fraction of samples";
  sp.y_label = "mm";
  io::save_line_plot(c.out + "/sorted_errors.png",
                     {sorted_series("MPJPE-SC", e_sc), sorted_series("MPJPE-PA", e_pa)}, sp);
  EvalResult res;
  res.results["dataset"] = "3dpw";
  res.results["data_root"] = o.data_root;
  res.results["protocol"] = protocol_json(o, det ? &*det : nullptr);
  res.results["npz"] = d.npz_path;
  res.results["num_samples"] = N;
  res.results["model"] = model_json(c);
  io::Json t;
  t["mpjpe_sc_mm"] = num_or_null(sc);
  t["mpjpe_pa_mm"] = num_or_null(pa);
  t["paper_predicted_inputs"] =
      paper.at("predicted/mpjpe_sc").is_number()
          ? io::Json(io::Json::Object{{"mpjpe_sc_mm", paper.at("predicted/mpjpe_sc")},
                                      {"mpjpe_pa_mm", paper.at("predicted/mpjpe_pa")}})
          : io::Json();
  t["paper_gt_synthetic_inputs"] =
      io::Json(io::Json::Object{{"mpjpe_sc_mm", paper.at("gt_synthetic/mpjpe_sc")},
                                {"mpjpe_pa_mm", paper.at("gt_synthetic/mpjpe_pa")}});
  res.results["table5"] = t;
  res.markdown = md;
  return res;
}

}  // namespace

void Ssp3dEvalOptions::check() const {
  MSHAPE_CHECK(!group_sizes.empty(), "group_sizes: at least one group size");
  for (int g : group_sizes) MSHAPE_CHECK(g >= 1, "group_sizes: sizes must be >= 1, got ", g);
  MSHAPE_CHECK(num_shuffles >= 1, "num_shuffles must be >= 1, got ", num_shuffles);
  MSHAPE_CHECK(bbox_scale > 0, "bbox_scale must be > 0, got ", bbox_scale);
}

void Pw3dEvalOptions::check() const {
  MSHAPE_CHECK(joints2d != data::Pw3dJoints2d::kNone,
               "joints2d: expected auto, part or openpose, got none");
  MSHAPE_CHECK(focal_length > 0, "focal_length must be > 0, got ", focal_length);
}

void EvalOptions::check() const {
  MSHAPE_CHECK(dataset == EvalDataset::kSynthetic || !data_root.empty(), "data_root: the ",
               enum_name(dataset), " folder is required (--data-root DIR)");
  MSHAPE_CHECK(detector_context >= 1.0 && detector_context <= 10.0,
               "detector_context must be in [1,10], got ", detector_context);
  MSHAPE_CHECK(max_samples >= 0, "max_samples must be >= 0, got ", max_samples);
  MSHAPE_CHECK(!refine || dataset == EvalDataset::kSynthetic,
               "refine: test-time refinement is implemented for dataset=synthetic only (the ",
               enum_name(dataset), " path does not refine yet)");
  refinement.check();
  for (double l : calibration_levels)
    MSHAPE_CHECK(l > 0 && l < 1, "calibration_levels: each level must be in (0,1), got ", l);
}

io::Json paper_figures() {
  io::Json p;
  auto cc = [](double clean, double corrupted) {
    return io::Json(io::Json::Object{{"clean", clean}, {"corrupted", corrupted}});
  };
  io::Json s;
  s["single/pc"] = cc(14.4, 15.1);
  s["quadruplets/mean"] = cc(13.1, 13.3);
  s["quadruplets/pc"] = cc(13.0, 12.8);
  s["pairs_front_left_back_right/pc"] = cc(13.5, 13.4);
  s["pairs_front_back_left_right/pc"] = cc(13.6, 13.8);
  p["synthetic"] = s;
  io::Json q;
  q["1/pc"] = 15.2;
  q["2/pc"] = 13.9;
  q["3/pc"] = 13.6;
  q["4/pc"] = 13.5;
  q["5/pc"] = 13.3;
  q["5/mean"] = 13.6;
  q["gt_inputs/pve_t_sc"] = 14.4;
  q["gt_inputs/pve_pa"] = 69.9;
  q["straps/single"] = 15.9;
  q["straps/5/mean"] = 14.4;
  p["ssp3d"] = q;
  io::Json w;
  w["predicted/mpjpe_sc"] = 90.9;
  w["predicted/mpjpe_pa"] = 61.0;
  w["gt_synthetic/mpjpe_sc"] = 64.3;
  w["gt_synthetic/mpjpe_pa"] = 45.7;
  p["3dpw"] = w;
  return p;
}

EvalResult run_evaluation(const EvalOptions& options, const std::string& out_dir) {
  options.check();
  make_dirs(out_dir);
  add_log_file(out_dir + "/log.txt");
  EvalOptions resolved = options;
  io::write_resolved_config(out_dir, resolved);
  Context c;
  c.o = options;
  c.out = out_dir;
  c.device = apply_runtime(options.runtime);
  c.predictor = Predictor::from_checkpoint(options.checkpoint, options.body_model, c.device,
                                           options.predictor);
  c.body_model_path = c.predictor->body_model_path();
  auto& body = c.predictor->body();
  // SSP-3D and 3DPW labels are SMPL parameters: scoring them with another body
  // model's vertices gives numbers that mean nothing.
  constexpr int64_t kSmplVertices = 6890;
  if (options.dataset != EvalDataset::kSynthetic && body->num_vertices() != kSmplVertices &&
      !options.allow_body_model_mismatch)
    fail(c.body_model_path, ": the network's body model has ", body->num_vertices(),
         " vertices, but ", enum_name(options.dataset),
         " labels are SMPL parameters (6890 vertices): evaluate a network trained on SMPL "
         "(train --set body_model=<SMPL neutral npz>, docs/body_models.md) and pass "
         "body_model_male/body_model_female for gendered ground truth, or --set "
         "allow_body_model_mismatch=true to score anyway (the figures then mean nothing)");
  spdlog::info("eval: {} from {} into {}", enum_name(options.dataset),
               options.data_root.empty() ? std::string(kDefaultSyntheticRoot) : options.data_root,
               out_dir);
  EvalResult r;
  if (options.dataset == EvalDataset::kSynthetic) {
    r = evaluate_synthetic(c);
  } else if (options.dataset == EvalDataset::kSsp3d) {
    r = evaluate_ssp3d(c);
  } else {
    r = evaluate_pw3d(c);
  }
  r.out_dir = out_dir;
  r.results["paper"] = paper_figures().at(enum_name(options.dataset));
  io::save_json(out_dir + "/results.json", r.results);
  write_text(out_dir + "/results.md", r.markdown);
  spdlog::info("eval: wrote {}/results.md", out_dir);
  return r;
}

}  // namespace mshape::pipeline
