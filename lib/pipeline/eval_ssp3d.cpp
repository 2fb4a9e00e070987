#include "pipeline/eval_ssp3d.h"

#include <spdlog/fmt/fmt.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "core/error.h"
#include "data/proxy.h"
#include "eval/metrics.h"
#include "model/combine.h"
#include "pipeline/paper_figures.h"

namespace mshape::pipeline {

Ssp3dEvaluator::Ssp3dEvaluator(const EvalContext& context) : c_(context) {
  const EvalOptions& o = c_.options;
  data::Ssp3dOptions so;
  so.root = o.data_root;
  so.grouping = o.ssp3d.grouping;
  d_ = data::load_ssp3d(so);
  N_ = o.max_samples > 0 ? std::min(o.max_samples, d_.size()) : d_.size();
  NB_ = c_.predictor.info().num_betas;
  MSHAPE_CHECK(NB_ <= d_.shapes.size(1), "ssp3d: the network predicts ", NB_,
               " betas, labels have ", d_.shapes.size(1));
  encoding_ = c_.predictor.info().encoding;
  input_.bbox_scale = o.ssp3d.bbox_scale;
  input_.joint_threshold = o.ssp3d.joint_threshold;
  gt_ = std::make_unique<GroundTruthBodies>(o, c_.predictor.body_model_path(), NB_, c_.device);
  if (o.proxies == EvalProxies::kDetector) det_.emplace(o, c_.predictor.info());
}

Ssp3dEvaluator::~Ssp3dEvaluator() = default;

void Ssp3dEvaluator::reset() {
  next_ = 0;
  bar_.reset();
  means_.clear();
  vars_.clear();
  gt_tpose_.clear();
  single_.clear();
  pve_pa_.clear();
  refined_.clear();
}

std::optional<EvalInputs> Ssp3dEvaluator::next_inputs() {
  if (next_ >= N_) {
    if (bar_) bar_->finish();
    bar_.reset();
    return std::nullopt;
  }
  if (!bar_) bar_ = std::make_unique<ProgressBar>(N_, "ssp3d");
  const int64_t n = std::min(proxy_chunk(encoding_.resolution), N_ - next_);
  std::vector<encoding::Proxy> proxies;
  for (int64_t k = next_; k < next_ + n; ++k) {
    if (!det_) {
      proxies.push_back(data::ssp3d_proxy(d_, k, encoding_, input_));
    } else {
      // bbox_centres are stored (row, col); the tight box side is bbox_whs.
      const auto ctr = d_.bbox_centres[k];
      proxies.push_back(det_->make(d_.image_path(k), ctr[1].item<double>(),
                                   ctr[0].item<double>(), d_.bbox_whs[k].item<double>()));
    }
  }
  EvalInputs in;
  in.begin = next_;
  in.proxies = encoding::stack_proxies(proxies);
  if (c_.options.refine) in.targets = RefinementLog::front_end_targets(proxies);
  next_ += n;
  return in;
}

void Ssp3dEvaluator::process(const EvalInputs& in, const Distributions& outputs) {
  const int64_t i = in.begin, n = in.size();
  // Each image refined as its own group; groups are fused afterwards
  // (summarize), from the refined Gaussians, as from the network's.
  const Distributions p =
      c_.options.refine ? refined_.refine_each(c_, outputs, in.targets) : outputs;
  const std::vector<char> g(d_.genders.begin() + i, d_.genders.begin() + i + n);
  const auto betas = d_.shapes.slice(0, i, i + n).slice(1, 0, NB_);
  const auto tt = gt_->tpose(betas, g);
  const auto tp = c_.predictor.tpose_vertices(p.shape_mean);
  const auto e1 = to_doubles(eval::error_sc(tp, tt) * 1000.0);
  single_.insert(single_.end(), e1.begin(), e1.end());
  // PVE-PA of the posed prediction (supplementary Table 6).
  const auto vp = c_.predictor.posed_vertices(p.shape_mean, p.pose_mean,
                                              camera_frame_orient(p.global_orient));
  const auto vt = gt_->posed(betas, d_.poses.slice(0, i, i + n), g);
  const auto e2 = to_doubles(eval::error_pa(vp, vt) * 1000.0);
  pve_pa_.insert(pve_pa_.end(), e2.begin(), e2.end());
  gt_tpose_.push_back(tt);
  means_.push_back(p.shape_mean);
  vars_.push_back(p.shape_var);
  if (bar_) bar_->tick(n);
}

namespace {

// Per N and method: per-image error (its group's shape), averaged over shuffles.
struct Cell {
  std::vector<double> per_shuffle_image_mean, per_shuffle_group_mean;
  std::vector<double> first_shuffle_per_image;
};

// PVE-T-SC (mm) of each group's combined shape against its subject's T-pose.
std::vector<double> group_errors(DistributionPredictor& predictor,
                                 const std::vector<data::EvalGroup>& groups, const at::Tensor& mu,
                                 const at::Tensor& var, const at::Tensor& gt_tpose, bool pc) {
  std::vector<torch::Tensor> shapes, targets;
  for (const auto& g : groups) {
    const auto idx = torch::tensor(g.indices, torch::kInt64);
    const auto comb =
        pc ? model::combine_product_of_gaussians(mu.index_select(0, idx), var.index_select(0, idx))
           : model::combine_mean(mu.index_select(0, idx), var.index_select(0, idx));
    shapes.push_back(comb.mean.to(torch::kFloat));
    targets.push_back(gt_tpose[g.indices[0]]);
  }
  std::vector<double> ge;
  const auto pred = torch::stack(shapes), tgt = torch::stack(targets);
  for (int64_t i = 0; i < pred.size(0); i += kErrorChunk) {
    const int64_t n = std::min<int64_t>(kErrorChunk, pred.size(0) - i);
    const auto e = to_doubles(eval::error_sc(predictor.tpose_vertices(pred.slice(0, i, i + n)),
                                             tgt.slice(0, i, i + n)) *
                              1000.0);
    ge.insert(ge.end(), e.begin(), e.end());
  }
  return ge;
}

}  // namespace

EvalResult Ssp3dEvaluator::summarize(EvalReport& report) {
  const EvalOptions& o = c_.options;
  const auto mu = torch::cat(means_, 0), var = torch::cat(vars_, 0);
  const auto gt_tpose = torch::cat(gt_tpose_, 0);  // [N,V,3] (SSP-3D is small: 311 x V)
  const std::vector<int> subject(d_.subject.begin(), d_.subject.begin() + N_);

  std::map<std::pair<int, std::string>, Cell> cells;
  CsvTable gcsv({"shuffle_seed", "max_group_size", "method", "group", "subject", "size",
                 "pve_t_sc_mm"});
  for (int s = 0; s < o.ssp3d.num_shuffles; ++s) {
    const uint64_t seed = o.ssp3d.group_seed + uint64_t(s);
    for (int G : o.ssp3d.group_sizes) {
      const auto groups = data::make_eval_groups(subject, G, seed);
      for (const char* method : {"pc", "mean"}) {
        const auto ge = group_errors(c_.predictor, groups, mu, var, gt_tpose,
                                     std::string(method) == "pc");
        std::vector<double> per_image(size_t(N_), 0.0);
        for (size_t k = 0; k < groups.size(); ++k) {
          for (int64_t idx : groups[k].indices) per_image[size_t(idx)] = ge[k];
          gcsv.row({std::to_string(seed), std::to_string(G), method, std::to_string(k),
                    std::to_string(groups[k].subject), std::to_string(groups[k].indices.size()),
                    f3(ge[k])});
        }
        Cell& cell = cells[{G, method}];
        cell.per_shuffle_image_mean.push_back(mean_of(per_image));
        cell.per_shuffle_group_mean.push_back(mean_of(ge));
        if (s == 0) cell.first_shuffle_per_image = per_image;
      }
    }
  }

  std::string& md = report.md();
  md += "# SSP-3D (paper Tables 2 and 4)\n\n" + model_md(c_);
  const std::string inputs =
      det_ ? fmt::format("**proxies = detector** (the paper's protocol): {} on the images, the "
                         "labelled person picked by the dataset's box (x {} context); {} of {} "
                         "images without a detected person, scored with an empty proxy",
                         det_->describe(), o.detector_context, det_->failures().size(), N_)
           : std::string("**proxies = dataset**: the dataset's silhouettes and joints2D (the "
                         "paper's \"GT\" inputs of supplementary Table 6; its headline figures "
                         "use predicted inputs)");
  md += fmt::format(
      "Data: `{}`, {} images of {} subjects; {}; groups of at most N images per subject after a "
      "seeded shuffle (seed {}, {} shuffle(s)); each image is scored with its group's shape.\n\n",
      o.data_root, N_, d_.num_subjects, inputs, o.ssp3d.group_seed, o.ssp3d.num_shuffles);
  if (o.refine) md += RefinementLog::md(kFrontEndEvidence, kWeakCamera);
  md += "PVE-T-SC (mm):\n\n";
  MarkdownTable t2({"Max. input group size", "Method", "Ours", "Paper (predicted inputs)"});
  nlohmann::json table = nlohmann::json::array();
  for (int G : o.ssp3d.group_sizes) {
    for (const char* method : {"mean", "pc"}) {
      if (G == 1 && std::string(method) == "mean") continue;
      const Cell& cell = cells[{G, method}];
      const double ours = mean_of(cell.per_shuffle_image_mean);
      const double pap = published_figure("ssp3d", std::to_string(G) + "/" + method);
      nlohmann::json j;
      j["max_group_size"] = G;
      j["method"] = method;
      j["pve_t_sc_mm"] = num_or_null(ours);
      j["pve_t_sc_mm_std_over_shuffles"] = std_of(cell.per_shuffle_image_mean);
      j["pve_t_sc_mm_group_mean"] = num_or_null(mean_of(cell.per_shuffle_group_mean));
      j["paper"] = num_or_null(pap);
      table.push_back(j);
      const std::string label =
          G == 1 ? "Ours" : std::string("Ours + ") + (std::string(method) == "pc" ? "PC" : "Mean");
      t2.row({std::to_string(G), label,
              mm(ours) + (o.ssp3d.num_shuffles > 1
                              ? fmt::format(" ± {:.1f}", std_of(cell.per_shuffle_image_mean))
                              : std::string()),
              mm(pap)});
    }
  }
  md += t2.str();
  const double pa = mean_of(pve_pa_), sg = mean_of(single_);
  md += fmt::format(
      "\nSingle image, {} proxies: PVE-T-SC {} mm, PVE-PA {} mm (paper with the dataset's "
      "silhouettes and joints, supplementary Table 6: {} and {}).\n",
      enum_name(o.proxies), mm(sg), mm(pa), mm(published_figure("ssp3d", "gt_inputs/pve_t_sc")),
      mm(published_figure("ssp3d", "gt_inputs/pve_pa")));
  md += fmt::format(
      "STRAPS (paper Table 4): {} single, {} with Mean over groups of 5.\n\nFiles: "
      "per_sample.csv, groups.csv, sorted_errors.png, config.yaml.\n",
      mm(published_figure("ssp3d", "straps/single")),
      mm(published_figure("ssp3d", "straps/5/mean")));

  const int Gmax = o.ssp3d.group_sizes.empty()
                       ? 1
                       : *std::max_element(o.ssp3d.group_sizes.begin(), o.ssp3d.group_sizes.end());
  std::vector<std::string> columns = {"index", "fname", "subject", "gender", "pve_t_sc_single_mm",
                                      "pve_pa_single_mm", fmt::format("pve_t_sc_pc_n{}_mm", Gmax),
                                      fmt::format("pve_t_sc_mean_n{}_mm", Gmax)};
  if (o.refine) RefinementLog::add_csv_columns(columns);
  CsvTable csv(columns);
  const auto& pcN = cells[{Gmax, "pc"}].first_shuffle_per_image;
  const auto& meanN = cells[{Gmax, "mean"}].first_shuffle_per_image;
  for (int64_t i = 0; i < N_; ++i) {
    std::vector<std::string> row = {
        std::to_string(i), d_.fnames[size_t(i)], std::to_string(d_.subject[size_t(i)]),
        std::string(1, d_.genders[size_t(i)]), f3(single_[size_t(i)]), f3(pve_pa_[size_t(i)]),
        f3(pcN.empty() ? NAN : pcN[size_t(i)]), f3(meanN.empty() ? NAN : meanN[size_t(i)])};
    if (o.refine) refined_.add_csv_cells(row, size_t(i));
    csv.row(row);
  }
  report.write_csv("per_sample.csv", csv);
  report.write_csv("groups.csv", gcsv);
  std::vector<std::pair<std::string, std::vector<double>>> curves = {{"single", single_}};
  if (!meanN.empty()) curves.push_back({fmt::format("Mean, N <= {}", Gmax), meanN});
  if (!pcN.empty()) curves.push_back({fmt::format("PC, N <= {}", Gmax), pcN});
  report.sorted_errors_plot("sorted_errors.png", "SSP-3D: sorted per-sample PVE-T-SC",
                            "PVE-T-SC (mm)", curves);

  EvalResult res;
  res.results["dataset"] = "ssp3d";
  res.results["data_root"] = o.data_root;
  res.results["protocol"] = protocol_json(o, det_ ? &*det_ : nullptr);
  res.results["num_images"] = N_;
  res.results["num_subjects"] = d_.num_subjects;
  res.results["model"] = model_json(c_);
  res.results["table2_pve_t_sc_mm"] = table;
  res.results["single_pve_t_sc_mm"] = num_or_null(sg);
  res.results["single_pve_pa_mm"] = num_or_null(pa);
  if (o.refine) res.results["refinement"] = refined_.json(kWeakCameraKey);
  res.markdown = md;
  return res;
}

}  // namespace mshape::pipeline
