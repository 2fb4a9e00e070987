#include "demo/session.h"

#include <torch/torch.h>

#include <spdlog/spdlog.h>

#include <filesystem>

#include "body/open_model.h"
#include "core/error.h"
#include "io/config.h"

namespace mshape::demo {

namespace fs = std::filesystem;

void DemoConfig::check() const {
  MSHAPE_CHECK(!checkpoint.empty(), "checkpoint: must name a model file");
}

DemoSession::DemoSession(DemoConfig cfg) : cfg_(std::move(cfg)) {
  cfg_.check();
  const auto device = apply_runtime(cfg_.runtime);
  auto model = pipeline::load_model_file(cfg_.checkpoint, device);
  const auto& info = model.info;
  // The body model the network was trained with, unless one is configured.
  std::string body_path = cfg_.body_model;
  if (body_path.empty()) {
    std::error_code ec;
    body_path = !info.body_model.empty() && fs::exists(info.body_model, ec)
                    ? info.body_model
                    : std::string(body::kDefaultBodyModelPath);
  }
  MSHAPE_CHECK(fs::exists(body_path), body_path,
               ": body model not found (bash scripts/setup.sh builds the open body model)");
  body::BodyModelOptions bopt;
  bopt.model_path = body_path;
  bopt.num_betas = info.num_betas;
  body_cpu_ = body::BodyModel(bopt);
  body::BodyModel body_dev = device.is_cpu() ? body_cpu_ : body::BodyModel(bopt);
  predictor_ =
      std::make_unique<pipeline::Predictor>(std::move(model), body_dev, device, cfg_.predictor);
  // Proxies exactly as the network was trained on them.
  cfg_.front_end.proxy.resolution = info.resolution;
  cfg_.front_end.proxy.heatmap_sigma = info.heatmap_sigma;
  cfg_.front_end.proxy.heatmap_truncate = info.heatmap_truncate;
  cfg_.front_end.proxy.supersample = info.supersample;  // soft (area-coverage) silhouettes
  front_end_ = proxy::make_front_end(cfg_.front_end);
  spdlog::info("demo: {}", describe());
}

DemoSession::~DemoSession() = default;

std::string DemoSession::describe() const {
  const auto& m = predictor_->model();
  return str_cat("checkpoint ", m.path, " (step ", m.info.step, ", ", m.info.resolution, "x",
                 m.info.resolution, " proxies), body model ", body_cpu_->data().source,
                 ", front end ", front_end_->describe());
}

DemoResult DemoSession::run(const std::vector<std::string>& inputs, const std::string& out_dir) {
  const ProxyFn front = [this](const cv::Mat& rgb, const std::string& path, data::Proxy* out,
                               std::string* why) {
    try {
      *out = front_end_->process(rgb, path).proxy;
      return true;
    } catch (const proxy::NoPersonError& e) {
      *why = e.what();
    } catch (const std::exception& e) {
      *why = e.what();
    }
    return false;
  };
  const PredictFn predict = [this](const at::Tensor& x) { return predictor_->predict(x); };
  return run_demo(inputs, out_dir, cfg_.demo, *body_cpu_, front, predict, describe());
}

}  // namespace mshape::demo
