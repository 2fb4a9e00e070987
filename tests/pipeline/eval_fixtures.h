#pragma once
// Shared fixtures of the evaluation tests: a temporary folder, a small body
// model file and a randomly initialised small network saved as a model file.

#include <stdlib.h>
#include "core/torch_api.h"
#include <unistd.h>

#include <filesystem>
#include <string>

#include "body/body_model.h"
#include "body/model_data.h"
#include "common/test_support.h"
#include "model/head.h"
#include "pipeline/evaluate.h"
#include "pipeline/model_file.h"
#include "testing/figure_model.h"

namespace mshape::pipeline::test {

using mshape::test::TempDir;

// One folder for the whole test executable (fixtures shared across cases).
inline const TempDir& shared_dir() {
  static TempDir d;
  return d;
}

// 1500-vertex capsule figure as an SMPL-format npz.
inline const std::string& body_file() {
  static const std::string path = [] {
    synth::FigureModelOptions fo;
    fo.num_vertices = 1500;
    const std::string f = shared_dir().sub("figure.npz");
    body::save_body_model(f, synth::make_figure_model(fo));
    return f;
  }();
  return path;
}

inline body::BodyModel load_body() {
  body::BodyModelOptions bo;
  bo.model_path = body_file();
  return body::BodyModel(bo);
}

inline model::NetworkOptions tiny_network() {
  model::NetworkOptions n;
  n.encoder.width = 8;
  return n;
}

inline ModelInfo tiny_info() {
  ModelInfo info;
  info.encoding.resolution = 32;
  info.body_model = body_file();
  return info;
}

// A randomly initialised width-8 network at 32², saved once.
inline const std::string& model_file() {
  static const std::string path = [] {
    torch::manual_seed(7);
    model::DistributionNetwork net(tiny_network());
    const std::string f = shared_dir().sub("tiny_model.pt");
    save_model_file(f, net, tiny_network(), tiny_info());
    return f;
  }();
  return path;
}

// Options of the end-to-end evaluation tests: one CPU thread, 3 synthetic
// bodies at 64², the capsule figure as the body model (no SMPL model, hence
// allow_body_model_mismatch) and the datasets' own proxies (the guard and the
// detector protocol have tests of their own). The checkpoint is the caller's.
inline EvalOptions small_eval_options(EvalDataset dataset, const std::string& root) {
  EvalOptions o;
  o.runtime.threads = 1;
  o.runtime.device = "cpu";
  o.runtime.log_level = "warn";
  o.dataset = dataset;
  o.data_root = root;
  o.body_model = body_file();
  o.synthetic.num_bodies = 3;
  o.synthetic.threads = 1;
  o.synthetic.synth.encoding.resolution = 64;
  o.allow_body_model_mismatch = true;
  o.proxies = EvalProxies::kDataset;
  return o;
}

}  // namespace mshape::pipeline::test
