#include "pipeline/eval_common.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/image.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

int64_t proxy_chunk(int resolution) {
  const int64_t per = int64_t(encoding::kNumChannels) * resolution * resolution;
  return std::clamp<int64_t>((int64_t(1) << 26) / per, 16, 256);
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

GroundTruthGender ground_truth_gender(const EvalOptions& o) {
  if (o.gender != GroundTruthGender::kAuto) return o.gender;
  return !o.body_model_male.empty() && !o.body_model_female.empty() ? GroundTruthGender::kGendered
                                                                    : GroundTruthGender::kNeutral;
}

GroundTruthBodies::GroundTruthBodies(const EvalOptions& o, const std::string& neutral_path,
                                     int num_betas, const c10::Device& device)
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

body::BodyModel& GroundTruthBodies::model(char gender) {
  const char g = gendered_ ? gender : 'n';
  auto it = models_.find(g);
  MSHAPE_CHECK(it != models_.end(), "no ground-truth body model for gender '", gender, "'");
  return it->second;
}

int64_t GroundTruthBodies::num_vertices() { return models_.begin()->second->num_vertices(); }

at::Tensor GroundTruthBodies::tpose(const at::Tensor& betas, const std::vector<char>& genders) {
  return by_gender(genders, betas.size(0), [&](body::BodyModel& m, const torch::Tensor& idx) {
    return m->tpose(betas.index_select(0, idx).to(device_, torch::kFloat)).vertices;
  });
}

at::Tensor GroundTruthBodies::posed(const at::Tensor& betas, const at::Tensor& pose72,
                                    const std::vector<char>& genders) {
  return by_gender(genders, betas.size(0), [&](body::BodyModel& m, const torch::Tensor& idx) {
    const auto p = pose72.index_select(0, idx).to(device_, torch::kFloat);
    return m
        ->forward(betas.index_select(0, idx).to(device_, torch::kFloat),
                  p.slice(1, 3).contiguous(), p.slice(1, 0, 3).contiguous())
        .vertices;
  });
}

void GroundTruthBodies::add(char g, const std::string& path, int num_betas, const char* key) {
  auto m = load_body(path, num_betas, key);
  m->to(device_, torch::kFloat);
  models_.emplace(g, m);
}

template <class F>
at::Tensor GroundTruthBodies::by_gender(const std::vector<char>& genders, int64_t n, F&& fn) {
  torch::NoGradGuard no_grad;
  MSHAPE_CHECK(int64_t(genders.size()) == n, "ground truth: ", genders.size(), " genders for ", n,
               " rows");
  torch::Tensor out;
  for (char g : {'n', 'm', 'f'}) {
    std::vector<int64_t> rows;
    for (int64_t i = 0; i < n; ++i)
      if ((gendered_ ? genders[size_t(i)] : 'n') == g) rows.push_back(i);
    if (rows.empty()) continue;
    const auto idx = torch::tensor(rows, torch::kInt64);
    const auto v = fn(model(g), idx).to(torch::kCPU);
    if (!out.defined()) out = torch::empty({n, v.size(1), 3}, torch::kFloat);
    out.index_copy_(0, idx, v);
  }
  return out;
}

DetectorProxies::DetectorProxies(const EvalOptions& o, const ModelInfo& info)
    : context_(o.detector_context), crop_to_box_(o.front_end.type != proxy::FrontEndType::kFiles) {
  encoding_ = info.encoding;
  front_end_ = proxy::make_front_end(o.front_end, encoding_);
}

encoding::Proxy DetectorProxies::make(const std::string& image_path, double cx, double cy,
                                      double tight_side) {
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

Distributions RefinementLog::refine_each(const EvalContext& c, const Distributions& p,
                                         const std::vector<refine::Target>& targets) {
  MSHAPE_CHECK(int64_t(targets.size()) == p.size(), "refinement: ", targets.size(),
               " targets for ", p.size(), " predictions");
  std::vector<int64_t> group_of(targets.size());
  for (size_t k = 0; k < group_of.size(); ++k) group_of[k] = int64_t(k);
  auto rr = refine::refine_group(*c.predictor.body(), p, targets, group_of, c.options.refinement);
  for (auto& rep : rr.images) reports_.push_back(std::move(rep));
  seconds_ += rr.seconds;
  return std::move(rr.refined);
}

std::vector<refine::Target> RefinementLog::front_end_targets(
    const std::vector<encoding::Proxy>& proxies) {
  std::vector<refine::Target> targets;
  targets.reserve(proxies.size());
  for (const auto& p : proxies) targets.push_back(refine::target_from_proxy(p));
  return targets;
}

void RefinementLog::clear() {
  reports_.clear();
  seconds_ = 0;
}

nlohmann::json RefinementLog::json(const std::string& camera) const {
  std::map<std::string, int64_t> counts;
  for (const auto& rep : reports_) ++counts[refine::status_name(rep.status)];
  nlohmann::json j;
  j["status_counts"] = nlohmann::json::object();
  for (const auto& [k, n] : counts) j["status_counts"][k] = n;
  j["seconds"] = seconds_;
  j["seconds_per_image"] = reports_.empty() ? 0.0 : seconds_ / double(reports_.size());
  if (!camera.empty()) j["camera"] = camera;
  return j;
}

std::string RefinementLog::md(const std::string& evidence, const std::string& camera) {
  return "Every prediction **refined** at test time (`refine=true`, refine/refine.h), each image "
         "its own group, against " + evidence + " before scoring, " + camera + ".\n\n";
}

void RefinementLog::add_csv_columns(std::vector<std::string>& columns) {
  for (const char* c : {"refine_status", "joint_rmse_before", "joint_rmse_after",
                        "refine_temperature"})
    columns.push_back(c);
}

void RefinementLog::add_csv_cells(std::vector<std::string>& row, size_t image) const {
  const auto& rep = reports_.at(image);
  row.push_back(refine::status_name(rep.status));
  row.push_back(fmt::format("{:.5f}", rep.joint_rmse_before));
  row.push_back(fmt::format("{:.5f}", rep.joint_rmse_after));
  row.push_back(fmt::format("{:.4f}", rep.temperature));
}

nlohmann::json protocol_json(const EvalOptions& o, const DetectorProxies* det) {
  nlohmann::json j;
  j["proxies"] = std::string(enum_name(o.proxies));
  if (det) {
    j["front_end"] = det->describe();
    j["detector_context"] = o.detector_context;
    nlohmann::json f = nlohmann::json::array();
    for (const auto& m : det->failures()) f.emplace_back(m);
    j["detector_failures"] = nlohmann::json(std::move(f));
  }
  return j;
}

nlohmann::json model_json(const EvalContext& c) {
  const auto& info = c.predictor.info();
  const ModelSummary s = c.predictor.summary();
  nlohmann::json m;
  m["file"] = s.file;
  m["kind"] = s.kind;
  m["step"] = info.step;
  m["resolution"] = info.encoding.resolution;
  m["encoder_width"] = s.encoder_width;
  m["body_model"] = c.predictor.body_model_path();
  m["device"] = c.device.str();
  m["ground_truth"] = std::string(enum_name(ground_truth_gender(c.options)));
  const TestTimeAugmentation& tta = c.options.predictor.tta;
  m["test_time_views"] = {{"views", tta.views()}, {"mirror", tta.mirror}, {"zooms", tta.zooms}};
  return m;
}

std::string model_md(const EvalContext& c) {
  const auto& info = c.predictor.info();
  const ModelSummary s = c.predictor.summary();
  const auto& o = c.options;
  return fmt::format(
      "Model: `{}` ({}, step {}, {}² proxies, encoder width {}; test-time {}); body model `{}`; "
      "ground truth: {}.\n\n",
      s.file, s.kind, info.step, info.encoding.resolution, s.encoder_width,
      o.predictor.tta.describe(), c.predictor.body_model_path(),
      ground_truth_gender(o) == GroundTruthGender::kGendered
          ? str_cat("gendered (", o.body_model_male, ", ", o.body_model_female, ")")
          : str_cat("neutral (", c.predictor.body_model_path(), ")"));
}

}  // namespace mshape::pipeline
