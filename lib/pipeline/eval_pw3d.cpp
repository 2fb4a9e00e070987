#include "pipeline/eval_pw3d.h"

#include <spdlog/fmt/fmt.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>

#include "core/error.h"
#include "data/proxy.h"
#include "data/ssp3d.h"
#include "eval/metrics.h"
#include "geometry/fit_translation.h"
#include "pipeline/paper_figures.h"
#include "render/camera.h"
#include "render/rasterizer.h"

namespace mshape::pipeline {

Pw3dEvaluator::Pw3dEvaluator(const EvalContext& context) : c_(context) {
  const EvalOptions& o = c_.options;
  auto& body = c_.predictor.body();
  regressor_ =
      data::load_h36m_regressor(o.pw3d.regressor, body->num_vertices()).to(torch::kFloat);
  data::Pw3dOptions po3;
  po3.image_root = o.data_root;
  po3.npz_path = o.pw3d.npz;
  const bool detector = o.proxies == EvalProxies::kDetector;
  po3.check_files = o.pw3d.check_files || detector;  // the detector reads every image
  po3.joints2d = o.pw3d.joints2d;
  d_ = data::load_pw3d(po3);
  MSHAPE_CHECK(detector || d_.joints2d_coco.defined(), d_.npz_path,
               ": no 2D joints ('part' or 'openpose', as in SPIN's 3dpw_test.npz); proxies=dataset "
               "needs them: use --set proxies=detector (the paper's protocol) on the images");
  N_ = o.max_samples > 0 ? std::min(o.max_samples, d_.size()) : d_.size();
  NB_ = c_.predictor.info().num_betas;
  encoding_ = c_.predictor.info().encoding;
  R_ = encoding_.resolution;
  gt_ = std::make_unique<GroundTruthBodies>(o, c_.predictor.body_model_path(), NB_, c_.device);
  MSHAPE_CHECK(gt_->num_vertices() == body->num_vertices(),
               "3dpw: ground-truth and prediction body models differ in vertex count (",
               gt_->num_vertices(), " vs ", body->num_vertices(), ")");
  input_.joint_threshold = o.pw3d.joint_threshold;
  if (detector) det_.emplace(o, c_.predictor.info());
}

Pw3dEvaluator::~Pw3dEvaluator() = default;

void Pw3dEvaluator::reset() {
  next_ = 0;
  bar_.reset();
  pending_vt_ = at::Tensor();
  e_sc_.clear();
  e_pa_.clear();
  refined_.clear();
}

std::optional<EvalInputs> Pw3dEvaluator::next_inputs() {
  if (next_ >= N_) {
    if (bar_) bar_->finish();
    bar_.reset();
    return std::nullopt;
  }
  if (!bar_) bar_ = std::make_unique<ProgressBar>(N_, "3dpw");
  const int64_t i = next_, n = std::min(proxy_chunk(R_), N_ - next_);
  const std::vector<char> g(d_.genders.begin() + i, d_.genders.begin() + i + n);
  const auto betas = d_.shape.slice(0, i, i + n).slice(1, 0, NB_);
  // [n,V,3] camera-frame orientation, no translation.
  pending_vt_ = gt_->posed(betas, d_.pose.slice(0, i, i + n), g).contiguous();
  std::vector<encoding::Proxy> proxies;
  if (det_) {
    // SPIN's box side (200·scale) has the 1.2 margin in it: the tight box is / 1.2.
    for (int64_t row = i; row < i + n; ++row)
      proxies.push_back(det_->make(d_.image_path(row), d_.center[row][0].item<double>(),
                                   d_.center[row][1].item<double>(),
                                   d_.box_size[row].item<double>() / 1.2));
  } else {
    proxies = rendered_proxies(i, n, pending_vt_, g);
  }
  EvalInputs in;
  in.begin = i;
  in.proxies = encoding::stack_proxies(proxies);
  if (c_.options.refine) in.targets = RefinementLog::front_end_targets(proxies);
  next_ += n;
  return in;
}

std::vector<encoding::Proxy> Pw3dEvaluator::rendered_proxies(int64_t i, int64_t n,
                                                             const at::Tensor& vt,
                                                             const std::vector<char>& g) {
  const double f = c_.options.pw3d.focal_length * R_ / 224.0;
  // The silhouette is rendered at R·supersample (the camera scaled with it);
  // make_proxy area-averages it to R when supersample > 1.
  const int ss = encoding_.supersample, Rf = R_ * ss;
  auto& body = c_.predictor.body();
  const at::Tensor faces_t = body->faces().to(torch::kCPU).to(torch::kInt).contiguous();
  const int32_t* faces = faces_t.data_ptr<int32_t>();
  const int64_t F = faces_t.size(0), V = vt.size(1);
  render::RasterOptions ropt;
  ropt.store_barycentrics = false;
  // COCO joints of the ground truth for the camera fit, from the same model.
  const auto betas = d_.shape.slice(0, i, i + n).slice(1, 0, NB_);
  const auto pose = d_.pose.slice(0, i, i + n);
  torch::Tensor coco;
  {
    torch::NoGradGuard no_grad;
    std::vector<torch::Tensor> cs;
    for (int64_t k = 0; k < n; ++k) {
      const auto p = pose.slice(0, k, k + 1).to(c_.device, torch::kFloat);
      cs.push_back(gt_->model(g[size_t(k)])
                       ->forward_joints(betas.slice(0, k, k + 1).to(c_.device, torch::kFloat),
                                        p.slice(1, 3).contiguous(), p.slice(1, 0, 3).contiguous())
                       .coco_joints.to(torch::kCPU));
    }
    coco = torch::cat(cs, 0).contiguous();
  }
  constexpr int J = data::kNumCoco;
  std::vector<encoding::Proxy> proxies(static_cast<size_t>(n));
  render::parallel_for(n, 0, [&](int64_t k) {
    const int64_t row = i + k;
    const encoding::CropTransform crop = data::pw3d_crop(d_, row, R_);
    const float* j = d_.joints2d_coco.data_ptr<float>() + row * J * 3;
    float j3[J * 3], uv[J * 2];  // j3: render-grid pixels
    uint8_t use[J];
    for (int q = 0; q < J; ++q) {
      double u, v;
      crop.apply(j[3 * q], j[3 * q + 1], &u, &v);
      j3[3 * q] = float(u * ss);
      j3[3 * q + 1] = float(v * ss);
      j3[3 * q + 2] = j[3 * q + 2];
      uv[2 * q] = float(u);
      uv[2 * q + 1] = float(v);
      use[q] = j[3 * q + 2] >= input_.joint_threshold && std::isfinite(u) && std::isfinite(v);
    }
    const auto t =
        geometry::fit_translation(coco.data_ptr<float>() + k * J * 3, uv, use, J, f, 0.5 * R_, R_);
    std::vector<float> vc(vt.data_ptr<float>() + k * V * 3, vt.data_ptr<float>() + (k + 1) * V * 3);
    for (int64_t q = 0; q < V; ++q)
      for (int a = 0; a < 3; ++a) vc[size_t(q * 3 + a)] += float(t[size_t(a)]);
    render::Fragments fr;
    render::rasterize(render::Camera::centred(f * ss, Rf, Rf), vc.data(), V, faces, F, ropt, fr);
    cv::Mat sil(Rf, Rf, CV_8UC1);
    for (int p = 0; p < Rf * Rf; ++p) sil.data[p] = fr.face_id[size_t(p)] >= 0 ? 1 : 0;
    proxies[size_t(k)] = encoding::make_proxy(
        sil, j3, encoding::square_crop(0.5 * Rf, 0.5 * Rf, Rf, R_), encoding_, input_);
  });
  return proxies;
}

void Pw3dEvaluator::process(const EvalInputs& in, const Distributions& outputs) {
  MSHAPE_CHECK(pending_vt_.defined() && pending_vt_.size(0) == in.size(),
               "3dpw: process() without the inputs of next_inputs()");
  const Distributions p =
      c_.options.refine ? refined_.refine_each(c_, outputs, in.targets) : outputs;
  const auto vp = c_.predictor.posed_vertices(p.shape_mean, p.pose_mean,
                                              camera_frame_orient(p.global_orient));
  const auto jp = data::regress_lsp14(vp, regressor_),
             jt = data::regress_lsp14(pending_vt_, regressor_);
  const auto a = to_doubles(eval::error_sc(jp, jt) * 1000.0),
             b = to_doubles(eval::error_pa(jp, jt) * 1000.0);
  e_sc_.insert(e_sc_.end(), a.begin(), a.end());
  e_pa_.insert(e_pa_.end(), b.begin(), b.end());
  pending_vt_ = at::Tensor();
  if (bar_) bar_->tick(in.size());
}

EvalResult Pw3dEvaluator::summarize(EvalReport& report) {
  const EvalOptions& o = c_.options;
  const double sc = mean_of(e_sc_), pa = mean_of(e_pa_);
  std::string& md = report.md();
  md += "# 3DPW (paper Table 5)\n\n" + model_md(c_);
  const std::string inputs =
      det_ ? fmt::format("**proxies = detector** (the paper's protocol, Table 5): {} on the "
                         "images, the labelled person picked by SPIN's center and scale (x {} "
                         "context); {} of {} images without a detected person, scored with an "
                         "empty proxy",
                         det_->describe(), o.detector_context, det_->failures().size(), N_)
           : fmt::format("**proxies = dataset**: silhouette of the ground-truth mesh rendered "
                         "with a camera fitted to the dataset's 2D joints ({}), heatmaps of those "
                         "joints (the paper's \"GT synthetic\" inputs, supplementary Table 6)",
                         d_.joints2d_source);
  md += fmt::format("Data: `{}` ({} samples), H36M regressor `{}`, 14 LSP joints. {}.\n\n",
                    d_.npz_path, N_, o.pw3d.regressor, inputs);
  if (o.refine) md += RefinementLog::md(kFrontEndEvidence, kWeakCamera);
  MarkdownTable t5({"Input", "MPJPE-SC (mm)", "MPJPE-PA (mm)"});
  t5.row({"Ours (this run)", mm(sc), mm(pa)});
  t5.row({"Paper, GT synthetic inputs (Table 6)",
          mm(published_figure("3dpw", "gt_synthetic/mpjpe_sc")),
          mm(published_figure("3dpw", "gt_synthetic/mpjpe_pa"))});
  t5.row({"Paper, predicted inputs (Table 5)", mm(published_figure("3dpw", "predicted/mpjpe_sc")),
          mm(published_figure("3dpw", "predicted/mpjpe_pa"))});
  md += t5.str();
  md += "\nFiles: per_sample.csv, sorted_errors.png, config.yaml.\n";
  std::vector<std::string> columns = {"index", "imgname", "gender", "mpjpe_sc_mm", "mpjpe_pa_mm"};
  if (o.refine) RefinementLog::add_csv_columns(columns);
  CsvTable csv(columns);
  for (int64_t i = 0; i < N_; ++i) {
    std::vector<std::string> row = {std::to_string(i), d_.imgnames[size_t(i)],
                                    std::string(1, d_.genders[size_t(i)]), f3(e_sc_[size_t(i)]),
                                    f3(e_pa_[size_t(i)])};
    if (o.refine) refined_.add_csv_cells(row, size_t(i));
    csv.row(row);
  }
  report.write_csv("per_sample.csv", csv);
  report.sorted_errors_plot("sorted_errors.png", "3DPW: sorted per-sample errors", "mm",
                            {{"MPJPE-SC", e_sc_}, {"MPJPE-PA", e_pa_}});

  EvalResult res;
  res.results["dataset"] = "3dpw";
  res.results["data_root"] = o.data_root;
  res.results["protocol"] = protocol_json(o, det_ ? &*det_ : nullptr);
  res.results["npz"] = d_.npz_path;
  res.results["num_samples"] = N_;
  res.results["model"] = model_json(c_);
  const auto figure = [](const char* key) { return num_or_null(published_figure("3dpw", key)); };
  nlohmann::json t;
  t["mpjpe_sc_mm"] = num_or_null(sc);
  t["mpjpe_pa_mm"] = num_or_null(pa);
  t["paper_predicted_inputs"]["mpjpe_sc_mm"] = figure("predicted/mpjpe_sc");
  t["paper_predicted_inputs"]["mpjpe_pa_mm"] = figure("predicted/mpjpe_pa");
  t["paper_gt_synthetic_inputs"]["mpjpe_sc_mm"] = figure("gt_synthetic/mpjpe_sc");
  t["paper_gt_synthetic_inputs"]["mpjpe_pa_mm"] = figure("gt_synthetic/mpjpe_pa");
  res.results["table5"] = t;
  if (o.refine) res.results["refinement"] = refined_.json(kWeakCameraKey);
  res.markdown = md;
  return res;
}

}  // namespace mshape::pipeline
