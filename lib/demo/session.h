#pragma once
// The demo app's configuration and a session that loads the trained model,
// the body model and the proxy front end once and runs the demo on any
// number of image groups (apps/demo.cpp, `bench demo`, tests).
//
// Config (YAML, `--config F`, `--set key=value`):
//   runtime:     threads, device, seed, log level (core/runtime.h)
//   checkpoint:  model file (pipeline/model_file.h), default data/checkpoints/default.pt
//   body_model:  SMPL-format npz; "" = the one the model was trained with
//                (ModelInfo::body_model) if it exists, else the open body model
//   front_end:   proxy/front_end.h (type embedded | files, ...); the proxy
//                encoding (resolution, heatmap σ, silhouette supersampling) is
//                the model file's (ModelInfo::encoding), not a key here
//   predictor:   pipeline/predictor.h (batch size, resize)
//   demo:        demo/demo.h (uncertainty samples, height_cm, picture sizes, ...)

#include <memory>
#include <string>
#include <vector>

#include "core/runtime.h"
#include "demo/demo.h"
#include "pipeline/predictor.h"
#include "proxy/front_end.h"

namespace mshape::demo {

using pipeline::kDefaultCheckpoint;  // its one home: pipeline/model_file.h

struct DemoConfig {
  RuntimeOptions runtime;
  std::string checkpoint = kDefaultCheckpoint;
  std::string body_model;
  proxy::FrontEndOptions front_end;
  pipeline::PredictorOptions predictor;
  DemoOptions demo;
  void visit(OptionsVisitor& v) {
    v.field("runtime", runtime);
    v.field("checkpoint", checkpoint);
    v.field("body_model", body_model);
    v.field("front_end", front_end);
    v.field("predictor", predictor);
    v.field("demo", demo);
  }
  void check() const;
};

class DemoSession {
 public:
  // Applies cfg.runtime (threads, seed), loads the model file, the body model
  // and the front end. Throws mshape::Error (one line, naming the file) if any
  // of them cannot be loaded.
  explicit DemoSession(DemoConfig cfg);
  ~DemoSession();

  // run_demo() with this session's front end and predictor.
  DemoResult run(const std::vector<std::string>& inputs, const std::string& out_dir);

  // "checkpoint data/checkpoints/default.pt (step N, 64²), front end <...>".
  std::string describe() const;
  const DemoConfig& config() const { return cfg_; }

 private:
  DemoConfig cfg_;
  std::unique_ptr<pipeline::Predictor> predictor_;
  body::BodyModel body_cpu_{nullptr};
  std::unique_ptr<proxy::ProxyFrontEnd> front_end_;
};

}  // namespace mshape::demo
