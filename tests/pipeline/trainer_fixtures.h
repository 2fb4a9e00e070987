#pragma once
// Shared fixtures of the trainer tests: a tiny figure body model, tiny
// training options, checkpoint readers.

#include "core/torch_api.h"
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "body/model_data.h"
#include "model/head.h"
#include "pipeline/trainer.h"
#include "testing/figure_model.h"

namespace mshape::test {

inline std::string temp_dir(const std::string& name) {
  namespace fs = std::filesystem;
  auto d =
      fs::temp_directory_path() / ("mshape_trainer_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d.string();
}

inline const std::string& body_file() {
  static const std::string path = [] {
    synth::FigureModelOptions fo;
    fo.num_vertices = 1500;
    auto data = synth::make_figure_model(fo);
    const std::string f = temp_dir("body") + "/figure.npz";
    body::save_body_model(f, data);
    return f;
  }();
  return path;
}

inline pipeline::TrainOptions tiny(int64_t steps) {
  pipeline::TrainOptions o;
  o.body_model = body_file();
  o.runtime.threads = 1;
  o.runtime.device = "cpu";
  o.runtime.seed = 3;
  o.network.encoder.width = 8;
  o.synth.encoding.resolution = 32;
  o.batch_size = 2;
  o.steps = steps;
  o.log_every = 1;
  o.plot_every = 2;
  o.checkpoint_every = 2;
  o.keep_checkpoints = 2;
  o.val_every = 2;
  o.val_samples = 4;
  o.loss.num_samples = 2;
  return o;
}

// metrics.csv rows without the timing columns (samples/s, data wait).
inline std::vector<std::string> csv_rows(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> rows;
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line))
    rows.push_back(line.substr(0, line.rfind(',', line.rfind(',') - 1)));
  return rows;
}

// Parameters then buffers of the network stored in a training checkpoint.
inline std::vector<torch::Tensor> checkpoint_params(const std::string& path,
                                                    const model::NetworkOptions& network) {
  torch::serialize::InputArchive a, m;
  a.load_from(path);
  a.read("model", m);
  model::DistributionNetwork net(network);
  net->load(m);
  std::vector<torch::Tensor> out;
  for (const auto& t : net->parameters()) out.push_back(t.detach().clone());
  for (const auto& t : net->buffers()) out.push_back(t.detach().clone());
  return out;
}

}  // namespace mshape::test
