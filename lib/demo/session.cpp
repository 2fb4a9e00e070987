#include "demo/session.h"

#include "core/torch_api.h"

#include <spdlog/spdlog.h>

#include "core/error.h"
#include "io/config.h"

namespace mshape::demo {

void DemoConfig::check() const {
  MSHAPE_CHECK(!checkpoint.empty(), "checkpoint: must name a model file");
}

DemoSession::DemoSession(DemoConfig cfg) : cfg_(std::move(cfg)) {
  cfg_.check();
  const auto device = apply_runtime(cfg_.runtime);
  predictor_ = pipeline::Predictor::from_checkpoint(cfg_.checkpoint, cfg_.body_model, device,
                                                    cfg_.predictor);
  const auto& info = predictor_->info();
  // The pictures and measurements run on the CPU.
  if (device.is_cpu()) {
    body_cpu_ = predictor_->body();
  } else {
    body::BodyModelOptions bopt;
    bopt.model_path = predictor_->body_model_path();
    bopt.num_betas = info.num_betas;
    body_cpu_ = body::BodyModel(bopt);
  }
  // Proxies exactly as the network was trained on them.
  front_end_ = proxy::make_front_end(cfg_.front_end, info.encoding);
  spdlog::info("demo: {}", describe());
}

DemoSession::~DemoSession() = default;

std::string DemoSession::describe() const {
  const auto& m = predictor_->model();
  return str_cat("checkpoint ", m.path, " (step ", m.info.step, ", ", m.info.encoding.resolution,
                 "x", m.info.encoding.resolution, " proxies), body model ", body_cpu_->data().source,
                 ", front end ", front_end_->describe());
}

DemoResult DemoSession::run(const std::vector<std::string>& inputs, const std::string& out_dir) {
  const ProxyFn front = [this](const cv::Mat& rgb, const std::string& path, encoding::Proxy* out,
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
  return run_demo(inputs, out_dir, cfg_.demo, *body_cpu_, front, predict, describe(),
                  predictor_->info().shape_prior_var);
}

}  // namespace mshape::demo
