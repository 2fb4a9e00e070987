#include "core/torch_api.h"
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "common/test_support.h"
#include "core/error.h"
#include "core/fs.h"
#include "eval_fixtures.h"
#include "io/config.h"
#include "pipeline/model_file.h"
#include "pipeline/predictor.h"
#include "pipeline/trainer.h"
#include "trainer_fixtures.h"

namespace fs = std::filesystem;
namespace p = mshape::pipeline;
namespace t = mshape::pipeline::test;
using Catch::Contains;

namespace {

torch::Tensor forward_all(mshape::model::DistributionNetwork& net, const torch::Tensor& x) {
  torch::NoGradGuard ng;
  net->eval();
  auto pr = net->forward(x);
  return torch::cat(
      {pr.pose_mean, pr.pose_log_var, pr.shape_mean, pr.shape_log_var, pr.global_raw, pr.cam}, 1);
}

using mshape::test::error_of;

// A 2-step training run (the trainer tests' tiny(): width 8, 32², a checkpoint at step 2)
// on the eval fixtures' body model, without validation, shared by the checkpoint tests.
const std::string& train_run() {
  static const std::string dir = [] {
    p::TrainOptions o = mshape::test::tiny(2);
    o.body_model = t::body_file();
    o.val_every = 0;
    o.val_samples = 2;
    const std::string d = t::shared_dir().sub("run");
    p::train(o, d, false);
    return d;
  }();
  return dir;
}

}  // namespace

TEST_CASE("model file round trip (float32 exact, float16 close and half the size)",
          "[pipeline][model_file]") {
  t::TempDir dir;
  torch::manual_seed(3);
  auto opts = t::tiny_network();
  mshape::model::DistributionNetwork net(opts);
  // Non-trivial batch-norm statistics, so buffers are checked too.
  net->train();
  {
    torch::NoGradGuard ng;
    net->forward(torch::rand({4, 18, 32, 32}));
  }
  auto info = t::tiny_info();
  info.step = 1234;
  // A non-default encoding, so every field's round trip is seen.
  info.encoding.heatmap_sigma = 3.25;
  info.encoding.heatmap_truncate = 2.5;
  info.encoding.supersample = 2;
  info.source = "somewhere/step_00001234.pt";
  info.shape_prior_var = 1.5;
  const auto x = torch::rand({3, 18, 32, 32});
  const auto want = forward_all(net, x);

  p::save_model_file(dir.sub("m32.pt"), net, opts, info, false);
  p::save_model_file(dir.sub("m16.pt"), net, opts, info, true);
  auto m = p::load_model_file(dir.sub("m32.pt"), torch::kCPU);
  CHECK(m.kind == "model_file");
  CHECK(m.info.step == 1234);
  CHECK(m.info.encoding.resolution == 32);
  CHECK(m.info.encoding == info.encoding);
  CHECK(m.info.source == info.source);
  CHECK(m.info.shape_prior_var == 1.5);
  CHECK(m.network.encoder.width == 8);
  CHECK(!m.net->is_training());
  CHECK(torch::equal(forward_all(m.net, x), want));

  auto h = p::load_model_file(dir.sub("m16.pt"), torch::kCPU);
  for (const auto& prm : h.net->parameters()) CHECK(prm.scalar_type() == torch::kFloat);
  CHECK(torch::allclose(forward_all(h.net, x), want, 2e-2, 2e-2));
  const auto s32 = fs::file_size(dir.sub("m32.pt")), s16 = fs::file_size(dir.sub("m16.pt"));
  CHECK(double(s16) < 0.6 * double(s32));
  info.shape_prior_var = 0;
  CHECK_THAT(error_of([&] { p::save_model_file(dir.sub("bad.pt"), net, opts, info, false); }),
             Contains("shape_prior_var must be positive and finite"));
  CHECK(!fs::exists(dir.sub("bad.pt")));
}

TEST_CASE("a trainer checkpoint and a run folder load with the run's config.yaml",
          "[pipeline][model_file]") {
  const std::string run = train_run();
  const std::string step = run + "/checkpoints/step_00000002.pt";
  auto a = p::load_model_file(step, torch::kCPU);
  auto b = p::load_model_file(run, torch::kCPU);
  CHECK(a.kind == "checkpoint");
  CHECK(b.path == step);
  CHECK(a.info.step == 2);
  CHECK(a.info.encoding.resolution == 32);
  CHECK(a.info.body_model == t::body_file());
  CHECK(!a.info.config_hash.empty());
  CHECK(a.info.shape_prior_var == 2.25);  // the run's synth.shape_var
  // The weights are the checkpoint's.
  torch::serialize::InputArchive ar, mar;
  ar.load_from(step);
  ar.read("model", mar);
  mshape::model::DistributionNetwork ref(a.network);
  ref->load(mar);
  const auto x = torch::rand({2, 18, 32, 32});
  CHECK(torch::equal(forward_all(a.net, x), forward_all(ref, x)));
  CHECK(torch::equal(forward_all(b.net, x), forward_all(ref, x)));

  // Exported to a model file (as export_model does) it gives the same outputs.
  t::TempDir dir;
  p::save_model_file(dir.sub("exported.pt"), a.net, a.network, a.info, false);
  auto c = p::load_model_file(dir.sub("exported.pt"), torch::kCPU);
  CHECK(torch::equal(forward_all(c.net, x), forward_all(ref, x)));
  CHECK(c.info.step == 2);
}

TEST_CASE("model loading errors are one line and name the file", "[pipeline][model_file]") {
  t::TempDir dir;
  CHECK_THAT(error_of([&] { p::load_model_file(dir.sub("nope.pt"), torch::kCPU); }),
             Contains("nope.pt: model file not found"));
  mshape::write_file_atomic(dir.sub("text.pt"), "hello\n");
  const auto not_model = error_of([&] { p::load_model_file(dir.sub("text.pt"), torch::kCPU); });
  CHECK_THAT(not_model, Contains("text.pt: not a model file or training checkpoint"));
  CHECK(not_model.find('\n') == std::string::npos);
  CHECK_THAT(error_of([&] { p::load_model_file(dir.path, torch::kCPU); }),
             Contains("not a training run"));

  // A checkpoint away from its run folder.
  const std::string step = train_run() + "/checkpoints/step_00000002.pt";
  fs::create_directories(dir.sub("lonely"));
  fs::copy_file(step, dir.sub("lonely/step.pt"));
  CHECK_THAT(error_of([&] { p::load_model_file(dir.sub("lonely/step.pt"), torch::kCPU); }),
             Contains("without its run's config.yaml"));

  // A run whose config describes another network: shape mismatch, naming the tensor.
  fs::create_directories(dir.sub("other/checkpoints"));
  fs::copy_file(step, dir.sub("other/checkpoints/step_00000002.pt"));
  p::TrainOptions o;
  mshape::io::load_config(o, train_run() + "/config.yaml");
  o.network.encoder.width = 16;
  mshape::io::write_resolved_config(dir.sub("other"), o);
  const auto mismatch = error_of(
      [&] { p::load_model_file(dir.sub("other/checkpoints/step_00000002.pt"), torch::kCPU); });
  CHECK_THAT(mismatch, Contains("shape mismatch for 'encoder."));
  CHECK_THAT(mismatch, Contains("other/config.yaml"));
}

TEST_CASE("average_models: the mean of every floating tensor; different networks are refused",
          "[pipeline][model_file]") {
  t::TempDir dir;
  auto opts = t::tiny_network();
  auto info = t::tiny_info();
  // Three networks with different weights and batch-norm statistics, saved as files.
  std::vector<std::string> files;
  for (int k = 0; k < 3; ++k) {
    torch::manual_seed(10 + k);
    mshape::model::DistributionNetwork net(opts);
    net->train();
    {
      torch::NoGradGuard ng;
      net->forward(torch::rand({4, 18, 32, 32}));
    }
    info.step = 100 * (k + 1);
    files.push_back(dir.sub("m" + std::to_string(k) + ".pt"));
    p::save_model_file(files.back(), net, opts, info, false);
  }
  std::vector<p::LoadedModel> models;
  for (const auto& f : files) models.push_back(p::load_model_file(f, torch::kCPU));
  // The expected mean, tensor by tensor, before average_models writes into models[0].
  std::map<std::string, torch::Tensor> want;
  for (const auto& item : models[0].net->named_parameters(true))
    want[item.key()] = (item.value() + *models[1].net->named_parameters(true).find(item.key()) +
                        *models[2].net->named_parameters(true).find(item.key())) / 3;
  for (const auto& item : models[0].net->named_buffers(true))
    want[item.key()] =
        item.value().is_floating_point()
            ? (item.value() + *models[1].net->named_buffers(true).find(item.key()) +
               *models[2].net->named_buffers(true).find(item.key())) / 3
            : item.value().clone();
  auto m = p::average_models(std::move(models));
  int64_t floating_buffers = 0;
  for (const auto& item : m.net->named_parameters(true))
    CHECK(torch::allclose(item.value(), want.at(item.key()), 1e-6, 1e-7));
  for (const auto& item : m.net->named_buffers(true)) {
    CHECK(torch::allclose(item.value(), want.at(item.key()), 1e-6, 1e-7));
    floating_buffers += item.value().is_floating_point();
  }
  CHECK(floating_buffers > 0);  // the running statistics were averaged too
  CHECK(m.info.step == 300);
  CHECK_THAT(m.info.source, Contains("mean of ") && Contains("m0.pt") && Contains("m2.pt"));
  CHECK(!m.net->is_training());

  // One model is returned as it is.
  std::vector<p::LoadedModel> one;
  one.push_back(p::load_model_file(files[1], torch::kCPU));
  const auto x = torch::rand({2, 18, 32, 32});
  const auto y = forward_all(one[0].net, x);
  auto same = p::average_models(std::move(one));
  CHECK(torch::equal(forward_all(same.net, x), y));
  CHECK(same.info.step == 200);

  // Another width, or another proxy encoding: one line naming the file.
  auto wide = opts;
  wide.encoder.width = 16;
  mshape::model::DistributionNetwork net16(wide);
  p::save_model_file(dir.sub("wide.pt"), net16, wide, info, false);
  auto finer = info;
  finer.encoding.heatmap_sigma += 1;
  mshape::model::DistributionNetwork net8(opts);
  p::save_model_file(dir.sub("finer.pt"), net8, opts, finer, false);
  for (const std::string other : {"wide.pt", "finer.pt"}) {
    std::vector<p::LoadedModel> pair;
    pair.push_back(p::load_model_file(files[0], torch::kCPU));
    pair.push_back(p::load_model_file(dir.sub(other), torch::kCPU));
    const auto e = error_of([&] { p::average_models(std::move(pair)); });
    CHECK_THAT(e, Contains(other + ": ") && Contains("cannot average them"));
    CHECK(e.find('\n') == std::string::npos);
  }
  CHECK_THAT(error_of([] { p::average_models({}); }), Contains("no model given"));
}

TEST_CASE("Predictor: batching equals one shot; resizing and its refusal",
          "[pipeline][predictor]") {
  auto body = t::load_body();
  auto m1 = p::load_model_file(t::model_file(), torch::kCPU);
  auto m2 = p::load_model_file(t::model_file(), torch::kCPU);
  p::PredictorOptions small;
  small.batch_size = 3;
  p::PredictorOptions big;
  big.batch_size = 64;
  p::Predictor a(std::move(m1), body, torch::kCPU, small);
  p::Predictor b(std::move(m2), t::load_body(), torch::kCPU, big);
  torch::manual_seed(1);
  const auto x = torch::rand({7, 18, 32, 32});
  const auto da = a.predict_all(x), db = b.predict_all(x);
  CHECK(da.size() == 7);
  CHECK(torch::allclose(da.shape_mean, db.shape_mean, 1e-5, 1e-6));
  CHECK(torch::allclose(da.shape_var, db.shape_var, 1e-5, 1e-6));
  CHECK(torch::allclose(da.pose_mean, db.pose_mean, 1e-5, 1e-6));
  CHECK(torch::allclose(da.pose_var, db.pose_var, 1e-5, 1e-6));
  CHECK(torch::allclose(da.global_orient, db.global_orient, 1e-5, 1e-5));
  CHECK(da.shape_mean.device().is_cpu());

  // 64² proxies are resampled to the model's 32² (a constant image stays constant).
  const auto big_in = torch::full({2, 18, 64, 64}, 0.25f);
  const auto prepared = a.prepare(big_in);
  CHECK(prepared.sizes() == torch::IntArrayRef({2, 18, 32, 32}));
  CHECK(prepared.select(1, 0).abs().max().item<float>() == 0.0f);  // silhouette 0.25 -> 0
  CHECK(torch::allclose(prepared.slice(1, 1), torch::full({2, 17, 32, 32}, 0.25f)));
  CHECK(a.predict(big_in).shape_mean.size(0) == 2);
  p::PredictorOptions strict;
  strict.resize = p::Resize::kReject;
  p::Predictor s(p::load_model_file(t::model_file(), torch::kCPU), t::load_body(), torch::kCPU,
                 strict);
  CHECK_THAT(error_of([&] { s.predict(big_in); }),
             Contains("are 64x64 but the model expects 32x32"));

  // Body helpers agree with the body model.
  const auto betas = torch::randn({3, 10});
  CHECK(torch::allclose(a.tpose_vertices(betas), body->tpose(betas).vertices, 1e-5, 1e-6));
  // γ = 0 in the body frame is a half turn about x in the camera frame.
  const auto cam = p::camera_frame_orient(torch::zeros({1, 3}));
  CHECK(cam.abs().sub(torch::tensor({{M_PI, 0.0, 0.0}}, cam.options())).abs().max().item<double>() <
        1e-5);
}
