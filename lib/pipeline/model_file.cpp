#include "pipeline/model_file.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "io/config.h"
#include "pipeline/trainer.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

namespace {

torch::Tensor bytes_tensor(const std::string& s) {
  auto t = torch::empty({int64_t(s.size())}, torch::kUInt8);
  if (!s.empty()) std::memcpy(t.data_ptr<uint8_t>(), s.data(), s.size());
  return t;
}

std::string tensor_bytes(const torch::Tensor& t) {
  const auto c = t.to(torch::kCPU).to(torch::kUInt8).contiguous();
  return std::string(reinterpret_cast<const char*>(c.data_ptr<uint8_t>()), size_t(c.numel()));
}

std::string what(const c10::Error& e) { return std::string(e.what_without_backtrace()); }

// Every parameter and buffer of `loaded` must have the shape it has in a
// freshly built network of the same options (Module::load replaces tensors
// without checking their shapes).
void check_shapes(const std::string& path, model::DistributionNetwork& loaded,
                  const model::NetworkOptions& options, const std::string& options_from) {
  model::DistributionNetwork ref(options);
  auto check = [&](const torch::OrderedDict<std::string, torch::Tensor>& got,
                   const torch::OrderedDict<std::string, torch::Tensor>& want) {
    for (const auto& item : want) {
      const torch::Tensor* g = got.find(item.key());
      MSHAPE_CHECK(g != nullptr, path, ": no tensor '", item.key(), "' in the file");
      MSHAPE_CHECK(g->sizes() == item.value().sizes(), path, ": shape mismatch for '", item.key(),
                   "': ", g->sizes(), " in the file, ", item.value().sizes(),
                   " for the network options of ", options_from);
    }
  };
  check(loaded->named_parameters(true), ref->named_parameters(true));
  check(loaded->named_buffers(true), ref->named_buffers(true));
}

LoadedModel finish(LoadedModel m, const c10::Device& device) {
  m.net->to(torch::kFloat);
  m.net->to(device);
  m.net->eval();
  spdlog::info("model: {} ({}, step {}, {}² proxies, width {})", m.path, m.kind, m.info.step,
               m.info.encoding.resolution, m.network.encoder.width);
  return m;
}

LoadedModel load_own_format(const std::string& path, torch::serialize::InputArchive& archive) {
  torch::Tensor network_t, info_t, fp16_t;
  torch::serialize::InputArchive weights;
  try {
    archive.read("network_yaml", network_t);
    archive.read("info_yaml", info_t);
    archive.read("fp16", fp16_t);
    archive.read("weights", weights);
  } catch (const c10::Error& e) {
    fail(path, ": incomplete model file (", what(e), ")");
  }
  LoadedModel m;
  m.path = path;
  m.kind = "model_file";
  io::Config::parse(tensor_bytes(network_t), path + " (network options)").bind(m.network);
  io::Config::parse(tensor_bytes(info_t), path + " (model info)").bind(m.info);
  m.net = model::DistributionNetwork(m.network);
  const bool fp16 = fp16_t.numel() > 0 && fp16_t.item<int64_t>() != 0;
  if (fp16) m.net->to(torch::kHalf);
  try {
    m.net->load(weights);
  } catch (const c10::Error& e) {
    fail(path, ": weights do not match the network options stored in the file (", what(e), ")");
  }
  check_shapes(path, m.net, m.network, "the file");
  return m;
}

LoadedModel load_checkpoint_format(const std::string& path,
                                   torch::serialize::InputArchive& archive) {
  torch::serialize::InputArchive weights;
  torch::Tensor step_t;
  const bool has_model = archive.try_read("model", weights);
  const bool has_step = archive.try_read("step", step_t);
  MSHAPE_CHECK(has_model && has_step, path,
               ": not a model file or training checkpoint (no 'format' or 'model'/'step' entries)");
  // The trainer writes <run>/config.yaml and <run>/checkpoints/step_*.pt.
  const fs::path dir = fs::path(path).parent_path();
  std::string config;
  for (const fs::path& c : {dir.parent_path() / "config.yaml", dir / "config.yaml"}) {
    if (fs::exists(c)) {
      config = c.string();
      break;
    }
  }
  MSHAPE_CHECK(
      !config.empty(), path, ": training checkpoint without its run's config.yaml (looked for ",
      (dir.parent_path() / "config.yaml").string(), "); the network options come from there");
  TrainOptions train;
  io::load_config(train, config);
  LoadedModel m;
  m.path = path;
  m.kind = "checkpoint";
  m.network = train.network;
  m.info = model_info_from_training(train);
  m.info.step = step_t.item<int64_t>();
  m.info.source = path;
  m.net = model::DistributionNetwork(m.network);
  try {
    m.net->load(weights);
  } catch (const c10::Error& e) {
    fail(path, ": weights do not match the network options of ", config, " (", what(e), ")");
  }
  check_shapes(path, m.net, m.network, config);
  return m;
}

}  // namespace

void ModelInfo::check() const {
  encoding.check();
  MSHAPE_CHECK(num_betas >= 1, "num_betas must be >= 1, got ", num_betas);
  MSHAPE_CHECK(shape_prior_var > 0 && std::isfinite(shape_prior_var),
               "shape_prior_var must be positive and finite, got ", shape_prior_var);
}

ModelInfo model_info_from_training(const TrainOptions& options) {
  ModelInfo info;
  info.encoding = options.synth.encoding;
  info.num_betas = options.network.head.num_betas;
  info.body_model = options.body_model;
  info.shape_prior_var = options.synth.shape_var;
  TrainOptions copy = options;
  info.config_hash = io::config_hash(copy);
  return info;
}

std::string resolve_model_path(const std::string& path) {
  if (!fs::is_directory(path)) return path;
  const fs::path latest = fs::path(path) / "checkpoints" / "latest";
  MSHAPE_CHECK(fs::exists(latest), path, ": a folder but not a training run (no ", latest.string(),
               ")");
  std::string name = read_text_file(latest.string());
  name = name.substr(0, name.find_first_of("\r\n"));
  MSHAPE_CHECK(!name.empty(), latest.string(), ": empty checkpoint pointer");
  return (fs::path(path) / "checkpoints" / name).string();
}

void save_model_file(const std::string& path, model::DistributionNetwork& net,
                     const model::NetworkOptions& network, const ModelInfo& info, bool fp16) {
  info.check();
  network.check();
  MSHAPE_CHECK(info.num_betas == network.head.num_betas, path, ": model info num_betas (",
               info.num_betas, ") differs from the network's head.num_betas (",
               network.head.num_betas, ")");
  // A float32 CPU copy (or float16 for storage); the caller's network is untouched.
  model::DistributionNetwork copy(network);
  {
    torch::NoGradGuard no_grad;
    auto src_p = net->named_parameters(true);
    auto src_b = net->named_buffers(true);
    for (auto& item : copy->named_parameters(true)) {
      const torch::Tensor* s = src_p.find(item.key());
      MSHAPE_CHECK(s && s->sizes() == item.value().sizes(), path, ": the network does not match ",
                   "its options at parameter '", item.key(), "'");
      item.value().copy_(*s);
    }
    for (auto& item : copy->named_buffers(true)) {
      const torch::Tensor* s = src_b.find(item.key());
      MSHAPE_CHECK(s && s->sizes() == item.value().sizes(), path, ": the network does not match ",
                   "its options at buffer '", item.key(), "'");
      item.value().copy_(*s);
    }
  }
  if (fp16) copy->to(torch::kHalf);
  torch::serialize::OutputArchive archive, weights;
  copy->save(weights);
  model::NetworkOptions n = network;
  ModelInfo i = info;
  archive.write("format", bytes_tensor(kModelFileFormat));
  archive.write("network_yaml", bytes_tensor(io::resolved_yaml(n)));
  archive.write("info_yaml", bytes_tensor(io::resolved_yaml(i)));
  archive.write("fp16", torch::tensor({int64_t(fp16 ? 1 : 0)}, torch::kInt64));
  archive.write("weights", weights);
  std::ostringstream os;
  archive.save_to(os);
  const std::string bytes = os.str();
  write_file_atomic(path, bytes.data(), bytes.size());
  spdlog::info("model file: {} ({:.1f} MB{})", path, bytes.size() / 1e6, fp16 ? ", fp16" : "");
}

LoadedModel average_models(std::vector<LoadedModel> models) {
  MSHAPE_CHECK(!models.empty(), "average_models: no model given");
  if (models.size() == 1) return std::move(models[0]);
  LoadedModel& out = models[0];
  // The info that must agree: what the inputs look like and what the network predicts.
  auto info_key = [](ModelInfo i) {
    i.step = 0;
    i.source.clear();
    i.config_hash.clear();
    return io::resolved_yaml(i);
  };
  model::NetworkOptions n0 = out.network;
  const std::string net0 = io::resolved_yaml(n0), info0 = info_key(out.info);
  std::string source = "mean of " + out.path;
  for (size_t k = 1; k < models.size(); ++k) {
    model::NetworkOptions nk = models[k].network;
    MSHAPE_CHECK(io::resolved_yaml(nk) == net0, models[k].path,
                 ": network options differ from those of ", out.path, "; cannot average them");
    MSHAPE_CHECK(info_key(models[k].info) == info0, models[k].path,
                 ": model info (proxy encoding, betas, body model or shape prior) differs from ",
                 out.path, "; cannot average them");
    source += ", " + models[k].path;
    out.info.step = std::max(out.info.step, models[k].info.step);
  }
  torch::NoGradGuard no_grad;
  const double w = 1.0 / double(models.size());
  auto average = [&](torch::OrderedDict<std::string, torch::Tensor> dst,
                     const std::vector<torch::OrderedDict<std::string, torch::Tensor>>& src) {
    for (auto& item : dst) {
      torch::Tensor& t = item.value();
      if (!t.is_floating_point()) continue;  // num_batches_tracked: the first model's
      auto sum = t.to(torch::kDouble);
      for (const auto& d : src) sum += d.find(item.key())->to(t.device(), torch::kDouble);
      t.copy_(sum * w);
    }
  };
  std::vector<torch::OrderedDict<std::string, torch::Tensor>> params, buffers;
  for (size_t k = 1; k < models.size(); ++k) {
    params.push_back(models[k].net->named_parameters(true));
    buffers.push_back(models[k].net->named_buffers(true));
  }
  average(out.net->named_parameters(true), params);
  average(out.net->named_buffers(true), buffers);
  out.info.source = source;
  out.path = source;
  spdlog::info("model: {} ({} models averaged)", source, models.size());
  return std::move(out);
}

LoadedModel load_model_file(const std::string& path_in, const c10::Device& device) {
  MSHAPE_CHECK(fs::exists(path_in), path_in, ": model file not found");
  const std::string path = resolve_model_path(path_in);
  MSHAPE_CHECK(fs::exists(path), path, ": checkpoint not found");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path, torch::kCPU);
  } catch (const c10::Error& e) {
    fail(path, ": not a model file or training checkpoint (unreadable archive: ",
         what(e).substr(0, what(e).find('\n')), ")");
  }
  torch::Tensor format_t;
  if (archive.try_read("format", format_t)) {
    const std::string format = tensor_bytes(format_t);
    MSHAPE_CHECK(format == kModelFileFormat, path, ": unsupported model file format '", format,
                 "' (expected ", kModelFileFormat, ")");
    return finish(load_own_format(path, archive), device);
  }
  return finish(load_checkpoint_format(path, archive), device);
}

}  // namespace mshape::pipeline
