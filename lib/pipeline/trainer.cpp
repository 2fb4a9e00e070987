#include "pipeline/trainer.h"

#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "body/body_model.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/random.h"
#include "core/torch_random.h"
#include "eval/metrics.h"
#include "geometry/rotation.h"
#include "io/config.h"
#include "io/plot.h"
#include "pipeline/model_file.h"
#include "pipeline/objective.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

std::string checkpoint_name(int64_t step) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "step_%08lld.pt", static_cast<long long>(step));
  return buf;
}

// Hash of what determines the training trajectory: everything but the
// length of the run, how often it reports, the thread count (which changes
// results only by the order of float sums) and the heap policy.
std::string trajectory_hash(const TrainOptions& options) {
  TrainOptions o = options;
  o.steps = 0;
  o.log_every = o.plot_every = o.checkpoint_every = o.val_every = 0;
  o.keep_checkpoints = 0;
  o.runtime.log_level = "info";
  o.runtime.threads = o.runtime.blas_threads = 0;
  o.runtime.keep_freed_memory = true;
  return io::config_hash(o);
}

struct ValSet {
  torch::Tensor proxy, pose, betas, global_orient;
};

// The fixed validation sets (trainer.h "Validation"): one seed for both, so
// the clean set holds the corrupted set's bodies, poses and camera
// translations without the corruptions, and the two columns differ only by them.
ValSet make_val_set(const TrainOptions& o, const body::BodyModel& body, bool clean) {
  synth::SynthOptions so = clean ? synth::clean_options(o.synth) : o.synth;
  so.seed = derive_seed(o.synth.seed, stream_id("validation"));
  synth::SynthGenerator gen(so, body);
  auto b = gen.generate(0, o.val_samples, std::max(1, o.data_workers));
  return {b.proxy, b.pose, b.betas, b.global_orient};
}

// PVE-T-SC, MPJPE-SC, PA-MPJPE (mm) and the global-orientation error
// (degrees) of the mean prediction on a validation set, and PVE-T-SC of
// always predicting the mean shape (the bar a model must beat).
ValidationFigures validate(model::DistributionNetwork& net, body::BodyModelImpl& body,
                           const ValSet& val, const torch::Device& device, int batch) {
  torch::NoGradGuard no_grad;
  net->eval();
  std::vector<torch::Tensor> pve, mpjpe, pa, orient, base;
  const int64_t n = val.proxy.size(0);
  for (int64_t i = 0; i < n; i += batch) {
    const int64_t e = std::min(n, i + batch);
    auto pred = net->forward(val.proxy.slice(0, i, e).to(device));
    auto betas = val.betas.slice(0, i, e).to(device);
    auto t_pred = body.tpose(pred.shape_mean).vertices;
    auto t_true = body.tpose(betas).vertices;
    pve.push_back(eval::error_sc(t_pred, t_true).cpu());
    base.push_back(eval::error_sc(body.tpose(torch::zeros_like(betas)).vertices, t_true).cpu());
    auto j_pred = body.forward_joints(pred.shape_mean, pred.pose_mean, pred.global_orient()).joints;
    auto j_true = body.forward_joints(betas, val.pose.slice(0, i, e).to(device),
                                      val.global_orient.slice(0, i, e).to(device))
                      .joints;
    mpjpe.push_back(eval::error_sc(j_pred, j_true).cpu());
    pa.push_back(eval::error_pa(j_pred, j_true).cpu());
    // Both rotations in the body frame (the camera flip would cancel anyway).
    const auto r_true =
        geometry::axis_angle_to_matrix(val.global_orient.slice(0, i, e).to(torch::kFloat64));
    orient.push_back(
        eval::rotation_geodesic_error(pred.global_rotmat.to(torch::kCPU, torch::kFloat64), r_true));
  }
  net->train();
  const auto deg = torch::cat(orient) * (180.0 / M_PI);
  ValidationFigures f;
  f.pve_t_sc_mm = 1000.0 * torch::cat(pve).mean().item<double>();
  f.mpjpe_sc_mm = 1000.0 * torch::cat(mpjpe).mean().item<double>();
  f.pa_mpjpe_mm = 1000.0 * torch::cat(pa).mean().item<double>();
  f.orient_median_deg = torch::quantile(deg, 0.5).item<double>();
  f.orient_mean_deg = deg.mean().item<double>();
  f.mean_shape_pve_t_sc_mm = 1000.0 * torch::cat(base).mean().item<double>();
  return f;
}

// Validation curves: one x (val_step) for every series; a figure an older
// val.csv lacks is NaN (the plot skips it).
struct Curves {
  std::vector<double> step, total, nll, glob, j2d, val_step;
  // Per set (0 corrupted, 1 clean): PVE-T-SC, MPJPE-SC, PA-MPJPE, orientation median.
  std::vector<double> val[2][4];
};

void plot_curves(const std::string& out_dir, const Curves& c) {
  io::PlotOptions po;
  po.title = "training losses";
  po.x_label = "step";
  io::save_line_plot(out_dir + "/loss.png",
                     {{"total", c.step, c.total},
                      {"NLL", c.step, c.nll},
                      {"glob", c.step, c.glob},
                      {"2D", c.step, c.j2d}},
                     po);
  if (!c.val_step.empty()) {
    io::PlotOptions pv;
    pv.title = "validation (mm; orientation: median, degrees)";
    pv.x_label = "step";
    pv.log_y = true;  // mm of shape (~10) and of joints (~100) on one axis
    // Short labels: the legend box is ~20 characters wide.
    static const char* const names[4] = {"PVE-T-SC", "MPJPE-SC", "PA-MPJPE", "orient (deg)"};
    std::vector<io::PlotSeries> series;
    for (int set = 0; set < 2; ++set)
      for (int k = 0; k < 4; ++k)
        series.push_back(
            {std::string(names[k]) + (set ? " clean" : ""), c.val_step, c.val[set][k]});
    io::save_line_plot(out_dir + "/val.png", series, pv);
  }
}

// Appends to a CSV, writing the header first when the file is new. Rows past
// `keep_until_step` (left by a run that died after its last checkpoint) are
// dropped on resume so the file matches the resumed trajectory.
class CsvLog {
 public:
  CsvLog(std::string path, std::string header, int64_t keep_until_step) : path_(std::move(path)) {
    std::vector<std::string> kept;
    if (fs::exists(path_)) {
      std::ifstream in(path_);
      std::string line;
      std::getline(in, line);
      while (std::getline(in, line)) {
        if (!line.empty() && std::stoll(line.substr(0, line.find(','))) <= keep_until_step)
          kept.push_back(line);
      }
    }
    std::string text = header + "\n";
    for (auto& l : kept) text += l + "\n";
    kept_ = std::move(kept);
    write_file_atomic(path_, text);
    out_.open(path_, std::ios::app);
    MSHAPE_CHECK(out_.good(), path_, ": cannot open for appending");
  }
  void row(const std::string& r) {
    out_ << r << "\n";
    out_.flush();
  }
  const std::string& path() const { return path_; }
  // Rows carried over from an earlier run (before the resumed step).
  const std::vector<std::string>& kept() const { return kept_; }

 private:
  std::string path_;
  std::vector<std::string> kept_;
  std::ofstream out_;
};

void save_checkpoint(const std::string& path, model::DistributionNetwork& net,
                     torch::optim::Adam& opt, int64_t step, const std::string& hash) {
  torch::serialize::OutputArchive archive;
  torch::serialize::OutputArchive model_archive, optim_archive;
  net->save(model_archive);
  opt.save(optim_archive);
  archive.write("model", model_archive);
  archive.write("optimizer", optim_archive);
  archive.write("step", torch::tensor({step}, torch::kInt64));
  std::vector<int64_t> hash_bytes(hash.begin(), hash.end());
  archive.write("config_hash", torch::tensor(hash_bytes, torch::kInt64));
  std::ostringstream os;
  archive.save_to(os);
  const std::string bytes = os.str();
  write_file_atomic(path, bytes.data(), bytes.size());
}

int64_t load_checkpoint(const std::string& path, model::DistributionNetwork& net,
                        torch::optim::Adam& opt, const std::string& expected_hash,
                        const torch::Device& device) {
  MSHAPE_CHECK(fs::exists(path), path, ": checkpoint not found");
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path, device);
  } catch (const c10::Error& e) {
    fail(path, ": not a readable checkpoint (", std::string(e.what_without_backtrace()), ")");
  }
  torch::Tensor step_t, hash_t;
  torch::serialize::InputArchive model_archive, optim_archive;
  try {
    archive.read("step", step_t);
    archive.read("config_hash", hash_t);
    archive.read("model", model_archive);
    archive.read("optimizer", optim_archive);
  } catch (const c10::Error& e) {
    fail(path, ": missing checkpoint entry (", std::string(e.what_without_backtrace()), ")");
  }
  std::string hash;
  auto h = hash_t.cpu();
  for (int64_t i = 0; i < h.numel(); ++i) hash.push_back(static_cast<char>(h[i].item<int64_t>()));
  MSHAPE_CHECK(hash == expected_hash, path,
               ": checkpoint was trained with a different config (hash ", hash, " vs ",
               expected_hash,
               "); only steps, logging cadence and thread counts may change on --resume");
  try {
    net->load(model_archive);
    opt.load(optim_archive);
  } catch (const c10::Error& e) {
    fail(path, ": model or optimiser state does not match the network (",
         std::string(e.what_without_backtrace()), ")");
  }
  return step_t.item<int64_t>();
}

// options.init_weights -> net: every parameter and buffer by name, shapes
// checked (the proxy resolution may differ: the encoder ends in global
// average pooling).
void init_from_weights(const TrainOptions& options, model::DistributionNetwork& net) {
  const std::string& path = options.init_weights;
  LoadedModel src = load_model_file(path, torch::kCPU);
  torch::NoGradGuard no_grad;
  auto copy = [&](const torch::OrderedDict<std::string, torch::Tensor>& from,
                  torch::OrderedDict<std::string, torch::Tensor> to) {
    for (auto& item : to) {
      const torch::Tensor* s = from.find(item.key());
      MSHAPE_CHECK(s != nullptr, path, ": init_weights has no tensor '", item.key(), "'");
      MSHAPE_CHECK(s->sizes() == item.value().sizes(), path, ": init_weights tensor '", item.key(),
                   "' is ", s->sizes(), ", the configured network needs ", item.value().sizes(),
                   " (network options differ)");
      item.value().copy_(*s);
    }
  };
  copy(src.net->named_parameters(true), net->named_parameters(true));
  copy(src.net->named_buffers(true), net->named_buffers(true));
  if (src.info.body_model != options.body_model) {
    spdlog::warn("init_weights {} was trained with body model {}, this run uses {}", src.path,
                 src.info.body_model, options.body_model);
  }
  spdlog::info("initialised from {} (step {}, {}² proxies; this run: {}²)", src.path, src.info.step,
               src.info.encoding.resolution, options.synth.encoding.resolution);
}

void prune_checkpoints(const std::string& dir, int keep) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) {
    const auto n = e.path().filename().string();
    if (n.rfind("step_", 0) == 0 && e.path().extension() == ".pt") names.push_back(n);
  }
  std::sort(names.begin(), names.end());
  for (size_t i = 0; i + keep < names.size(); ++i) fs::remove(fs::path(dir) / names[i]);
}

}  // namespace

void OptimOptions::check() const {
  MSHAPE_CHECK(lr > 0, "lr must be positive, got ", lr);
  MSHAPE_CHECK(weight_decay >= 0, "weight_decay must be >= 0, got ", weight_decay);
  MSHAPE_CHECK(grad_clip >= 0, "grad_clip must be >= 0, got ", grad_clip);
  MSHAPE_CHECK(final_lr_factor >= 0 && final_lr_factor <= 1,
               "final_lr_factor must be in [0,1], got ", final_lr_factor);
  MSHAPE_CHECK(warmup_steps >= 0, "warmup_steps must be >= 0, got ", warmup_steps);
}

double OptimOptions::lr_at(int64_t step, int64_t steps) const {
  double f = 1.0;
  if (schedule == LrSchedule::kCosine && steps > 0) {
    const double t = std::min(1.0, double(step) / double(steps));
    f = final_lr_factor + (1.0 - final_lr_factor) * 0.5 * (1.0 + std::cos(M_PI * t));
  }
  if (warmup_steps > 0 && step < warmup_steps) f *= double(step + 1) / double(warmup_steps);
  return lr * f;
}

void TrainOptions::check() const {
  MSHAPE_CHECK(!body_model.empty(), "body_model: path to an SMPL-format npz is required");
  MSHAPE_CHECK(batch_size >= 1, "batch_size must be >= 1, got ", batch_size);
  MSHAPE_CHECK(micro_batches >= 1, "micro_batches must be >= 1, got ", micro_batches);
  MSHAPE_CHECK(steps >= 0, "steps must be >= 0, got ", steps);
  MSHAPE_CHECK(data_workers >= 1, "data_workers must be >= 1, got ", data_workers);
  MSHAPE_CHECK(prefetch >= 1, "prefetch must be >= 1, got ", prefetch);
  MSHAPE_CHECK(log_every >= 1, "log_every must be >= 1, got ", log_every);
  MSHAPE_CHECK(plot_every >= 1, "plot_every must be >= 1, got ", plot_every);
  MSHAPE_CHECK(checkpoint_every >= 1, "checkpoint_every must be >= 1, got ", checkpoint_every);
  MSHAPE_CHECK(keep_checkpoints >= 1, "keep_checkpoints must be >= 1, got ", keep_checkpoints);
  MSHAPE_CHECK(val_every >= 0, "val_every must be >= 0, got ", val_every);
  MSHAPE_CHECK(val_samples >= 1, "val_samples must be >= 1, got ", val_samples);
  MSHAPE_CHECK(network.head.num_betas == synth.num_betas, "network.head.num_betas (",
               network.head.num_betas, ") must equal synth.num_betas (", synth.num_betas, ")");
  MSHAPE_CHECK(network.encoder.in_channels == 18,
               "network.encoder.in_channels must be 18 (silhouette + 17 heatmaps) for synthetic "
               "proxies, got ",
               network.encoder.in_channels);
}

void install_stop_handlers() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}
void request_stop() { g_stop.store(true); }

TrainResult train(const TrainOptions& options, const std::string& out_dir, bool resume,
                  const DistributedOptions& dist) {
  options.check();
  dist.check();
  g_stop.store(false);
  const int rank = dist.rank, world = dist.world_size, micro = options.micro_batches;
  const bool lead = rank == 0;  // the rank that writes outputs and validates
  make_dirs(out_dir);
  const std::string ckpt_dir = out_dir + "/checkpoints";
  if (lead) make_dirs(ckpt_dir);
  add_log_file(lead ? out_dir + "/log.txt" : str_cat(out_dir, "/log_rank", rank, ".txt"));
  const std::string hash = trajectory_hash(options);
  const torch::Device device = apply_runtime(options.runtime);
  std::unique_ptr<ProcessGroup> group;
  if (dist.enabled()) group = std::make_unique<ProcessGroup>(dist);

  body::BodyModelOptions bo;
  bo.model_path = options.body_model;
  bo.num_betas = options.synth.num_betas;
  body::BodyModel body(bo);  // CPU float32 copy for the generator
  body::BodyModel body_dev(body->data(), bo);
  body_dev->to(device);

  torch::manual_seed(static_cast<uint64_t>(options.runtime.seed));
  model::DistributionNetwork net(options.network);
  net->to(device);
  net->train();
  net->set_autocast(options.runtime.autocast);
  torch::optim::Adam opt(
      net->parameters(),
      torch::optim::AdamOptions(options.optim.lr).weight_decay(options.optim.weight_decay));

  TrainResult result;
  int64_t step = 0;
  const std::string latest_path = ckpt_dir + "/latest";
  if (resume) {
    MSHAPE_CHECK(fs::exists(latest_path), latest_path,
                 ": nothing to resume (no checkpoint pointer in this output folder)");
    const std::string name = read_text_file(latest_path);
    const std::string path = ckpt_dir + "/" + name.substr(0, name.find_first_of("\r\n"));
    step = load_checkpoint(path, net, opt, hash, device);
    result.last_checkpoint = path;
    spdlog::info("resumed from {} at step {}", path, step);
  } else if (!options.init_weights.empty()) {
    init_from_weights(options, net);
  }
  // Written only now: a --resume refused for a changed config must leave the
  // run's own config.yaml as it was.
  if (lead) {
    TrainOptions resolved = options;
    io::write_resolved_config(out_dir, resolved);
  }

  // Every rank starts from rank 0's weights (and, on resume, checks that all
  // ranks read the same step).
  std::vector<torch::Tensor> params = net->parameters();
  std::vector<torch::Tensor> float_buffers, other_buffers;
  for (auto& b : net->buffers()) {
    (b.is_floating_point() ? float_buffers : other_buffers).push_back(b);
  }
  if (group) {
    torch::NoGradGuard no_grad;
    std::vector<torch::Tensor> state = params;
    state.insert(state.end(), float_buffers.begin(), float_buffers.end());
    auto buf = flatten_to_buffer(state);
    group->broadcast(buf, 0);
    unflatten_from_buffer(buf, state);
    auto s = torch::tensor({double(step)}, torch::kFloat64);
    auto s_max = s.clone(), s_min = -s;
    group->all_reduce_max(s_max);
    group->all_reduce_max(s_min);
    MSHAPE_CHECK(s_max.item<double>() == -s_min.item<double>(),
                 "distributed resume: ranks loaded different checkpoints (steps ",
                 -s_min.item<double>(), " .. ", s_max.item<double>(),
                 "); every rank must see the same output folder");
  }

  // One synthetic stream per micro-batch of this rank (header: "Streams").
  const uint64_t seed = static_cast<uint64_t>(options.runtime.seed);
  auto stream_of = [&](int m) { return static_cast<uint64_t>(rank) * micro + m; };
  std::vector<std::unique_ptr<synth::SynthProducer>> producers;
  for (int m = 0; m < micro; ++m) {
    synth::SynthOptions so = options.synth;
    const uint64_t g = stream_of(m);
    if (g > 0) so.seed = derive_seed(options.synth.seed, stream_id("data-stream"), g);
    auto gen = std::make_shared<synth::SynthGenerator>(so, body);
    synth::ProducerOptions po;
    po.batch_size = options.batch_size;
    po.num_workers = options.data_workers;
    po.prefetch = options.prefetch;
    po.pin_memory = device.is_cuda();  // page-locked batches: asynchronous uploads
    po.first_batch = step;
    po.num_batches = std::max<int64_t>(0, options.steps - step);
    producers.push_back(std::make_unique<synth::SynthProducer>(gen, po));
  }
  auto loss_generator = [&](int m, int64_t s) {
    const uint64_t g = stream_of(m);
    const uint64_t sd = g == 0 ? seed : derive_seed(seed, stream_id("loss-stream"), g);
    return make_cpu_generator(sd, stream_id("loss"), static_cast<uint64_t>(s));
  };
  const ValSet val = lead ? make_val_set(options, body, false) : ValSet{};
  const ValSet val_clean = lead ? make_val_set(options, body, true) : ValSet{};

  std::unique_ptr<CsvLog> metrics, val_log;
  Curves curves;
  if (lead) {
    metrics =
        std::make_unique<CsvLog>(out_dir + "/metrics.csv",
                                 "step,loss,nll,glob,j2d,vert,lr,samples_per_s,data_wait_ms", step);
    val_log = std::make_unique<CsvLog>(out_dir + "/val.csv", kValCsvHeader, step);
    // On resume, the curves continue from the rows kept in the CSV files.
    auto columns = [](const std::string& row) {
      std::vector<double> v;
      std::stringstream ss(row);
      std::string cell;
      while (std::getline(ss, cell, ',')) v.push_back(std::strtod(cell.c_str(), nullptr));
      return v;
    };
    for (const auto& row : metrics->kept()) {
      const auto c = columns(row);
      if (c.size() < 5) continue;
      curves.step.push_back(c[0]);
      curves.total.push_back(c[1]);
      curves.nll.push_back(c[2]);
      curves.glob.push_back(c[3]);
      curves.j2d.push_back(c[4]);
    }
    // Columns of kValCsvHeader per curve (set, figure); rows of older runs
    // end after column 3.
    static const int kCol[2][4] = {{1, 2, 4, 5}, {7, 8, 9, 10}};
    for (const auto& row : val_log->kept()) {
      const auto c = columns(row);
      if (c.size() < 3) continue;
      curves.val_step.push_back(c[0]);
      for (int set = 0; set < 2; ++set)
        for (int k = 0; k < 4; ++k)
          curves.val[set][k].push_back(size_t(kCol[set][k]) < c.size() ? c[kCol[set][k]] : NAN);
    }
  }

  auto checkpoint = [&](int64_t s) {
    const std::string name = checkpoint_name(s);
    result.last_checkpoint = ckpt_dir + "/" + name;
    if (!lead) return;
    save_checkpoint(ckpt_dir + "/" + name, net, opt, s, hash);
    write_file_atomic(latest_path, name + "\n");
    prune_checkpoints(ckpt_dir, options.keep_checkpoints);
  };
  auto run_validation = [&](int64_t s) {
    if (!lead) return;
    const ValidationFigures f = validate(net, *body_dev, val, device, options.batch_size);
    const ValidationFigures k = validate(net, *body_dev, val_clean, device, options.batch_size);
    const double pve = f.pve_t_sc_mm, mpjpe = f.mpjpe_sc_mm;
    // Column order: kValCsvHeader.
    val_log->row(str_cat(s, ",", pve, ",", mpjpe, ",", f.mean_shape_pve_t_sc_mm, ",", f.pa_mpjpe_mm,
                         ",", f.orient_median_deg, ",", f.orient_mean_deg, ",", k.pve_t_sc_mm, ",",
                         k.mpjpe_sc_mm, ",", k.pa_mpjpe_mm, ",", k.orient_median_deg, ",",
                         k.orient_mean_deg));
    curves.val_step.push_back(double(s));
    for (int set = 0; set < 2; ++set) {
      const ValidationFigures& v = set ? k : f;
      const double figs[4] = {v.pve_t_sc_mm, v.mpjpe_sc_mm, v.pa_mpjpe_mm, v.orient_median_deg};
      for (int j = 0; j < 4; ++j) curves.val[set][j].push_back(figs[j]);
    }
    result.final_pve_t_sc_mm = pve;
    result.final_mpjpe_sc_mm = mpjpe;
    result.mean_shape_pve_t_sc_mm = f.mean_shape_pve_t_sc_mm;
    result.final_corrupted = f;
    result.final_clean = k;
    spdlog::info(
        "step {}: validation PVE-T-SC {:.1f} mm (mean-shape baseline {:.1f} mm, {:+.0f} %), "
        "MPJPE-SC {:.1f} mm, PA-MPJPE {:.1f} mm, orientation {:.1f}° median ({} samples); "
        "clean: PVE-T-SC {:.1f}, MPJPE-SC {:.1f}, PA-MPJPE {:.1f} mm, orientation {:.1f}°",
        s, pve, f.mean_shape_pve_t_sc_mm, 100.0 * (pve / f.mean_shape_pve_t_sc_mm - 1.0), mpjpe,
        f.pa_mpjpe_mm, f.orient_median_deg, options.val_samples, k.pve_t_sc_mm, k.mpjpe_sc_mm,
        k.pa_mpjpe_mm, k.orient_median_deg);
  };

  std::unique_ptr<ProgressBar> bar;
  if (lead) {
    bar = std::make_unique<ProgressBar>(options.steps, "train");
    bar->skip(step);  // a resumed run's rate and ETA count only this process's steps
  }
  const int64_t samples_per_step = int64_t(options.batch_size) * micro * world;
  auto window_start = Clock::now();
  double data_wait = 0;
  int64_t window_steps = 0;
  bool stop_all = false;  // distributed: some rank asked to stop during the last step
  synth::SynthBatch batch;
  while (step < options.steps) {
    if (group ? stop_all : g_stop.load()) {
      spdlog::warn("stop requested at step {}: saving a checkpoint", step);
      checkpoint(step);
      result.interrupted = true;
      break;
    }
    opt.zero_grad();
    // Micro-batches: gradients of loss/M accumulate; BatchNorm statistics are
    // averaged over the micro-batches (each starts from the same state), as
    // they are over ranks below.
    std::vector<torch::Tensor> bn_start, bn_sum;
    if (micro > 1) {
      for (auto& b : float_buffers) bn_start.push_back(b.detach().clone());
      for (auto& b : other_buffers) bn_start.push_back(b.detach().clone());
    }
    // [total, nll, glob, 2D, vertex] summed over micro-batches.
    constexpr int kTerms = 5;
    double terms_sum[kTerms] = {0, 0, 0, 0, 0};
    bool finite = true;
    std::string bad_terms;
    bool exhausted = false;
    for (int m = 0; m < micro && finite; ++m) {
      if (m > 0) {
        torch::NoGradGuard no_grad;
        size_t k = 0;
        for (auto& b : float_buffers) b.copy_(bn_start[k++]);
        for (auto& b : other_buffers) b.copy_(bn_start[k++]);
      }
      auto t0 = Clock::now();
      if (!producers[m]->next(batch)) {
        exhausted = true;
        break;
      }
      data_wait += since(t0);
      const bool async = device.is_cuda();  // the producer pinned the batch
      Targets t{batch.pose.to(device, async), batch.betas.to(device, async),
                batch.global_orient.to(device, async), batch.joints2d.to(device, async),
                batch.visibility.to(device, async)};
      auto pred = net->forward(batch.proxy.to(device, async));
      auto loss_gen = loss_generator(m, step);
      auto terms = compute_objective(pred, t, *body_dev, options.loss, loss_gen);
      // One device-to-host copy for the five scalars (one sync on CUDA, not five).
      const auto host = [&] {
        torch::NoGradGuard no_grad;
        return torch::stack({terms.total, terms.nll, terms.glob, terms.j2d, terms.vert})
            .to(torch::kCPU, torch::kFloat64);
      }();
      const double* v = host.data_ptr<double>();
      if (!std::isfinite(v[0])) {
        finite = false;
        bad_terms =
            str_cat("total ", v[0], ", nll ", v[1], ", glob ", v[2], ", 2D ", v[3], ", vertex ",
                    v[4], world > 1 ? str_cat(", rank ", rank) : std::string());
        break;
      }
      for (int i = 0; i < kTerms; ++i) terms_sum[i] += v[i];
      (micro > 1 ? terms.total / double(micro) : terms.total).backward();
      if (micro > 1) {
        torch::NoGradGuard no_grad;
        for (size_t i = 0; i < float_buffers.size(); ++i) {
          if (m == 0) {
            bn_sum.push_back(float_buffers[i].detach().clone());
          } else {
            bn_sum[i].add_(float_buffers[i]);
          }
        }
      }
    }
    if (exhausted) break;
    if (micro > 1 && finite) {
      torch::NoGradGuard no_grad;
      for (size_t i = 0; i < float_buffers.size(); ++i) float_buffers[i].copy_(bn_sum[i] / micro);
    }
    if (group) {
      // One all-reduce per step: [grads | BN statistics | 4 loss terms |
      // stop flag | non-finite flag].
      torch::NoGradGuard no_grad;
      std::vector<torch::Tensor> grads;
      for (auto& p : params) {
        if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
        if (!finite) p.mutable_grad().zero_();
        grads.push_back(p.mutable_grad());
      }
      auto buf =
          torch::cat({flatten_to_buffer(grads), flatten_to_buffer(float_buffers),
                      torch::tensor({float(terms_sum[0]), float(terms_sum[1]), float(terms_sum[2]),
                                     float(terms_sum[3]), float(terms_sum[4]),
                                     g_stop.load() ? 1.0f : 0.0f, finite ? 0.0f : 1.0f})
                          .to(device)});
      group->all_reduce_sum(buf);
      const int64_t ng = buf.numel() - (kTerms + 2);
      auto tail = buf.slice(0, ng).cpu();
      stop_all = tail[kTerms].item<float>() > 0;
      if (tail[kTerms + 1].item<float>() > 0 && finite) {
        finite = false;
        bad_terms = "on another rank";
      }
      if (finite) {
        buf.slice(0, 0, ng).div_(double(world));
        auto body_part = buf.slice(0, 0, ng);
        std::vector<torch::Tensor> state = grads;
        state.insert(state.end(), float_buffers.begin(), float_buffers.end());
        unflatten_from_buffer(body_part, state);
        for (int i = 0; i < kTerms; ++i) terms_sum[i] = tail[i].item<float>() / world;
      }
    } else {
      for (double& x : terms_sum) x /= micro;
    }
    if (!finite) {
      const std::string msg = str_cat(
          "step ", step, ": loss is not finite (", bad_terms, "); stopping. Last good checkpoint: ",
          result.last_checkpoint.empty() ? std::string("none") : result.last_checkpoint);
      spdlog::error("{}", msg);
      if (bar) bar->finish();
      fail(msg);
    }
    if (options.optim.grad_clip > 0) {
      torch::nn::utils::clip_grad_norm_(net->parameters(), options.optim.grad_clip);
    }
    const double lr = options.optim.lr_at(step, options.steps);
    for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
    opt.step();
    ++step;
    ++window_steps;
    if (bar) bar->tick();
    result.last_step = step;

    if (lead && (step % options.log_every == 0 || step == options.steps)) {
      const double elapsed = since(window_start);
      const double sps = window_steps * samples_per_step / std::max(elapsed, 1e-9);
      const double total = terms_sum[0];
      metrics->row(str_cat(step, ",", total, ",", terms_sum[1], ",", terms_sum[2], ",",
                           terms_sum[3], ",", terms_sum[4], ",",
                           options.optim.lr_at(step - 1, options.steps), ",", sps, ",",
                           1000.0 * data_wait / window_steps));
      curves.step.push_back(double(step));
      curves.total.push_back(total);
      curves.nll.push_back(terms_sum[1]);
      curves.glob.push_back(terms_sum[2]);
      curves.j2d.push_back(terms_sum[3]);
      bar->set_postfix(fmt::format("loss {:.3f} | {:.1f} samples/s", total, sps));
      window_start = Clock::now();
      window_steps = 0;
      data_wait = 0;
    }
    if (options.val_every > 0 && step % options.val_every == 0) run_validation(step);
    if (lead && step % options.plot_every == 0) plot_curves(out_dir, curves);
    if (step % options.checkpoint_every == 0 || step == options.steps) checkpoint(step);
  }
  if (bar) bar->finish();
  if (!result.interrupted && (options.val_every == 0 || step % options.val_every != 0)) {
    run_validation(step);
  }
  if (lead) plot_curves(out_dir, curves);
  if (group) {
    // The ranks must end with identical weights: compare with rank 0's.
    torch::NoGradGuard no_grad;
    std::vector<torch::Tensor> state = params;
    state.insert(state.end(), float_buffers.begin(), float_buffers.end());
    auto mine = flatten_to_buffer(state);
    auto lead_copy = mine.clone();
    group->broadcast(lead_copy, 0);
    auto diff = (mine - lead_copy).abs().max().to(torch::kFloat64).reshape({1});
    group->all_reduce_max(diff);
    result.rank_divergence = diff.item<double>();
    spdlog::info("distributed: ranks end with a max parameter difference of {:.3g}",
                 result.rank_divergence);
    MSHAPE_CHECK(result.rank_divergence == 0.0,
                 "distributed: ranks diverged (max parameter difference ", result.rank_divergence,
                 ")");
  }
  spdlog::info("{} at step {}; checkpoint {}", result.interrupted ? "stopped" : "finished", step,
               result.last_checkpoint.empty() ? std::string("none") : result.last_checkpoint);
  return result;
}

}  // namespace mshape::pipeline
