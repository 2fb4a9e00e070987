#include "pipeline/trainer.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adam.h>

#include <algorithm>
#include <atomic>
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
#include "core/timer.h"
#include "core/torch_random.h"
#include "eval/metrics.h"
#include "geometry/rotation.h"
#include "io/config.h"
#include "io/plot.h"
#include "pipeline/model_file.h"
#include "pipeline/objective.h"
#include "pipeline/predictor.h"

namespace mshape::pipeline {

namespace fs = std::filesystem;

namespace {
std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop.store(true); }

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
// always predicting the mean shape (the bar a model must beat). The network
// is asked through the predictor seam (pipeline/distribution_predictor.h),
// as eval asks it; the figures are computed with its body model, on its
// device, in batches of its vertex_batch().
ValidationFigures validate(DistributionPredictor& predictor, const ValSet& val) {
  const Distributions d = predictor.predict_all(val.proxy);
  const c10::Device device = predictor.device();
  auto& body = *predictor.body();
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> pve, mpjpe, pa, orient, base;
  const int64_t n = val.proxy.size(0), batch = predictor.vertex_batch();
  for (int64_t i = 0; i < n; i += batch) {
    const int64_t e = std::min(n, i + batch);
    const auto rows = [&](const torch::Tensor& t) { return t.slice(0, i, e).to(device); };
    const auto betas = rows(val.betas), shape = rows(d.shape_mean);
    const auto t_true = body.tpose(betas).vertices;
    pve.push_back(eval::error_sc(body.tpose(shape).vertices, t_true).cpu());
    base.push_back(eval::error_sc(body.tpose(torch::zeros_like(betas)).vertices, t_true).cpu());
    const auto j_pred = body.forward_joints(shape, rows(d.pose_mean), rows(d.global_orient)).joints;
    const auto j_true =
        body.forward_joints(betas, rows(val.pose), rows(val.global_orient)).joints;
    mpjpe.push_back(eval::error_sc(j_pred, j_true).cpu());
    pa.push_back(eval::error_pa(j_pred, j_true).cpu());
    // Both rotations in the body frame (the camera flip would cancel anyway).
    const auto r_true =
        geometry::axis_angle_to_matrix(val.global_orient.slice(0, i, e).to(torch::kFloat64));
    const auto r_pred =
        geometry::axis_angle_to_matrix(d.global_orient.slice(0, i, e).to(torch::kFloat64));
    orient.push_back(eval::rotation_geodesic_error(r_pred, r_true));
  }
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

// The loss terms of one step as metrics.csv logs them, unweighted:
// [total, nll, glob, 2D, vertex, 3D joints], under these column names (the
// metrics.csv header is built from them, and resume finds them by name).
constexpr int kTerms = 6;
constexpr const char* kTermColumns[kTerms] = {"loss", "nll", "glob", "j2d", "vert", "j3d"};

// Loss curves: term[i] per logged step, as metrics.csv holds them (a column an
// older metrics.csv lacks is NaN). Validation curves: one x (val_step) for
// every series; a figure an older val.csv lacks is NaN (the plot skips it).
struct Curves {
  std::vector<double> step, term[kTerms], val_step;
  // Per set (0 corrupted, 1 clean): PVE-T-SC, MPJPE-SC, PA-MPJPE, orientation median.
  std::vector<double> val[2][4];
};

// loss.png shows each term as it enters the total, λ · term (docs/training.md
// "Output folder"), so the curves add up to the total and show the balance
// the weights strike; a term whose weight is 0 is left out.
void plot_curves(const std::string& out_dir, const Curves& c, const model::LossOptions& loss) {
  io::PlotOptions po;
  po.title = "training losses, weighted (lambda * term)";
  po.x_label = "step";
  const double weight[kTerms] = {1.0,           1.0,
                                 loss.lambda_glob,   loss.lambda_2d,
                                 loss.lambda_vertex, loss.lambda_joints3d};
  static const char* const names[kTerms] = {"total", "NLL", "glob", "2D", "vertex", "3D joints"};
  std::vector<io::PlotSeries> series;
  for (int i = 0; i < kTerms; ++i) {
    if (weight[i] == 0) continue;
    std::vector<double> y(c.term[i].size());
    for (size_t k = 0; k < y.size(); ++k) y[k] = weight[i] * c.term[i][k];
    series.push_back({names[i], c.step, std::move(y)});
  }
  io::save_line_plot(out_dir + "/loss.png", series, po);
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
      std::getline(in, kept_header_);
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
  // Rows carried over from an earlier run (before the resumed step), and the
  // header they were written under ("" for a new file).
  const std::vector<std::string>& kept() const { return kept_; }
  const std::string& kept_header() const { return kept_header_; }

 private:
  std::string path_, kept_header_;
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

namespace {

// The cells of one CSV row.
std::vector<std::string> csv_cells(const std::string& row) {
  std::vector<std::string> v;
  std::stringstream ss(row);
  std::string cell;
  while (std::getline(ss, cell, ',')) v.push_back(cell);
  return v;
}

// Reads the numeric cells of one CSV row (non-numbers read as 0).
std::vector<double> csv_columns(const std::string& row) {
  std::vector<double> v;
  for (const auto& cell : csv_cells(row)) v.push_back(std::strtod(cell.c_str(), nullptr));
  return v;
}

// metrics.csv's header: the step, the kTerms loss terms, then the rate, the
// throughput and the data wait (the row log_step writes).
std::string metrics_header() {
  std::string h = "step";
  for (const char* name : kTermColumns) h += std::string(",") + name;
  return h + ",lr,samples_per_s,data_wait_ms";
}

// On resume, the curves continue from the rows kept in the CSV files.
void curves_from_csv(const CsvLog& metrics, const CsvLog& val_log, Curves& curves) {
  // Each term's column in the header the kept rows were written under: runs
  // older than the vertex and 3D joint terms lack those columns (NaN).
  const auto names = csv_cells(metrics.kept_header());
  size_t col[kTerms];
  for (int i = 0; i < kTerms; ++i)
    col[i] = size_t(std::find(names.begin(), names.end(), kTermColumns[i]) - names.begin());
  for (const auto& row : metrics.kept()) {
    const auto c = csv_columns(row);
    if (c.size() < 5) continue;
    curves.step.push_back(c[0]);
    for (int i = 0; i < kTerms; ++i) curves.term[i].push_back(col[i] < c.size() ? c[col[i]] : NAN);
  }
  // Columns of kValCsvHeader per curve (set, figure); rows of older runs
  // end after column 3.
  static const int kCol[2][4] = {{1, 2, 4, 5}, {7, 8, 9, 10}};
  for (const auto& row : val_log.kept()) {
    const auto c = csv_columns(row);
    if (c.size() < 3) continue;
    curves.val_step.push_back(c[0]);
    for (int set = 0; set < 2; ++set)
      for (int k = 0; k < 4; ++k)
        curves.val[set][k].push_back(size_t(kCol[set][k]) < c.size() ? c[kCol[set][k]] : NAN);
  }
}

// The kTerms loss terms of one step, summed over micro-batches (then
// averaged), and whether every micro-batch's loss was finite.
struct StepTerms {
  double sum[kTerms] = {0, 0, 0, 0, 0, 0};
  bool finite = true;
  std::string bad_terms;   // the non-finite terms, for the error
  bool exhausted = false;  // a producer ran out of batches
};

// One training run: train() calls its phases in order. The members are the
// state the phases share (what was one 344-line function's locals).
class TrainRun {
 public:
  TrainRun(const TrainOptions& options, const std::string& out_dir, const DistributedOptions& dist)
      : o_(options),
        out_dir_(out_dir),
        ckpt_dir_(out_dir + "/checkpoints"),
        latest_path_(ckpt_dir_ + "/latest"),
        rank_(dist.rank),
        world_(dist.world_size),
        micro_(options.micro_batches),
        lead_(dist.rank == 0) {
    make_dirs(out_dir_);
    if (lead_) make_dirs(ckpt_dir_);
    add_log_file(lead_ ? out_dir_ + "/log.txt" : str_cat(out_dir_, "/log_rank", rank_, ".txt"));
    hash_ = trajectory_hash(o_);
    device_ = apply_runtime(o_.runtime);
    if (dist.enabled()) group_ = std::make_unique<ProcessGroup>(dist);
  }

  void build_model(bool resume);
  void sync_ranks_at_start();
  void open_data();
  void open_logs();
  void run_steps();
  void finish();
  TrainResult result() const { return result_; }

 private:
  void checkpoint(int64_t s);
  void run_validation(int64_t s);
  void forward_micro_batches(StepTerms& t, synth::SynthBatch& batch);
  void all_reduce_step(StepTerms& t);
  void update_weights();
  void log_step(const StepTerms& t);
  void check_ranks_agree();

  const TrainOptions& o_;
  const std::string out_dir_, ckpt_dir_, latest_path_;
  const int rank_, world_, micro_;
  const bool lead_;  // the rank that writes outputs and validates
  std::string hash_;
  torch::Device device_{torch::kCPU};
  std::unique_ptr<ProcessGroup> group_;

  body::BodyModel body_{nullptr}, body_dev_{nullptr};
  model::DistributionNetwork net_{nullptr};
  std::unique_ptr<torch::optim::Adam> opt_;
  std::vector<torch::Tensor> params_, float_buffers_, other_buffers_;

  std::vector<std::unique_ptr<synth::SynthProducer>> producers_;
  ValSet val_, val_clean_;
  std::unique_ptr<CsvLog> metrics_, val_log_;
  Curves curves_;
  std::unique_ptr<ProgressBar> bar_;

  TrainResult result_;
  int64_t step_ = 0;
  // The log window: time, data wait and steps since the last metrics row.
  Timer window_;
  double data_wait_ = 0;
  int64_t window_steps_ = 0;
  bool stop_all_ = false;  // distributed: some rank asked to stop during the last step
};

// Body model, network and optimiser; the step and weights of a resumed run
// (or the init weights); then the resolved config.
void TrainRun::build_model(bool resume) {
  body::BodyModelOptions bo;
  bo.model_path = o_.body_model;
  bo.num_betas = o_.synth.num_betas;
  body_ = body::BodyModel(bo);  // CPU float32 copy for the generator
  body_dev_ = body::BodyModel(body_->data(), bo);
  body_dev_->to(device_);

  torch::manual_seed(static_cast<uint64_t>(o_.runtime.seed));
  net_ = model::DistributionNetwork(o_.network);
  net_->to(device_);
  net_->train();
  net_->set_autocast(o_.runtime.autocast);
  opt_ = std::make_unique<torch::optim::Adam>(
      net_->parameters(), torch::optim::AdamOptions(o_.optim.lr).weight_decay(o_.optim.weight_decay));

  if (resume) {
    MSHAPE_CHECK(fs::exists(latest_path_), latest_path_,
                 ": nothing to resume (no checkpoint pointer in this output folder)");
    const std::string name = read_text_file(latest_path_);
    const std::string path = ckpt_dir_ + "/" + name.substr(0, name.find_first_of("\r\n"));
    step_ = load_checkpoint(path, net_, *opt_, hash_, device_);
    result_.last_checkpoint = path;
    result_.last_step = step_;  // also when no step is left to take
    spdlog::info("resumed from {} at step {}", path, step_);
  } else if (!o_.init_weights.empty()) {
    init_from_weights(o_, net_);
  }
  // Written only now: a --resume refused for a changed config must leave the
  // run's own config.yaml as it was.
  if (lead_) {
    TrainOptions resolved = o_;
    io::write_resolved_config(out_dir_, resolved);
  }
  params_ = net_->parameters();
  for (auto& b : net_->buffers()) {
    (b.is_floating_point() ? float_buffers_ : other_buffers_).push_back(b);
  }
}

// Every rank starts from rank 0's weights (and, on resume, checks that all
// ranks read the same step).
void TrainRun::sync_ranks_at_start() {
  if (!group_) return;
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> state = params_;
  state.insert(state.end(), float_buffers_.begin(), float_buffers_.end());
  auto buf = flatten_to_buffer(state);
  group_->broadcast(buf, 0);
  unflatten_from_buffer(buf, state);
  auto s = torch::tensor({double(step_)}, torch::kFloat64);
  auto s_max = s.clone(), s_min = -s;
  group_->all_reduce_max(s_max);
  group_->all_reduce_max(s_min);
  MSHAPE_CHECK(s_max.item<double>() == -s_min.item<double>(),
               "distributed resume: ranks loaded different checkpoints (steps ",
               -s_min.item<double>(), " .. ", s_max.item<double>(),
               "); every rank must see the same output folder");
}

// Stream of micro-batch m of this rank (header: "Streams").
uint64_t stream_of(int rank, int micro, int m) { return static_cast<uint64_t>(rank) * micro + m; }

// One synthetic stream per micro-batch of this rank; the validation sets.
void TrainRun::open_data() {
  for (int m = 0; m < micro_; ++m) {
    synth::SynthOptions so = o_.synth;
    const uint64_t g = stream_of(rank_, micro_, m);
    if (g > 0) so.seed = derive_seed(o_.synth.seed, stream_id("data-stream"), g);
    auto gen = std::make_shared<synth::SynthGenerator>(so, body_);
    synth::ProducerOptions po;
    po.batch_size = o_.batch_size;
    po.num_workers = o_.data_workers;
    po.prefetch = o_.prefetch;
    po.pin_memory = device_.is_cuda();  // page-locked batches: asynchronous uploads
    po.first_batch = step_;
    po.num_batches = std::max<int64_t>(0, o_.steps - step_);
    producers_.push_back(std::make_unique<synth::SynthProducer>(gen, po));
  }
  if (lead_) {
    val_ = make_val_set(o_, body_, false);
    val_clean_ = make_val_set(o_, body_, true);
  }
}

void TrainRun::open_logs() {
  if (!lead_) return;
  metrics_ = std::make_unique<CsvLog>(out_dir_ + "/metrics.csv", metrics_header(), step_);
  val_log_ = std::make_unique<CsvLog>(out_dir_ + "/val.csv", kValCsvHeader, step_);
  curves_from_csv(*metrics_, *val_log_, curves_);
}

void TrainRun::checkpoint(int64_t s) {
  const std::string name = checkpoint_name(s);
  result_.last_checkpoint = ckpt_dir_ + "/" + name;
  if (!lead_) return;
  save_checkpoint(ckpt_dir_ + "/" + name, net_, *opt_, s, hash_);
  write_file_atomic(latest_path_, name + "\n");
  prune_checkpoints(ckpt_dir_, o_.keep_checkpoints);
}

void TrainRun::run_validation(int64_t s) {
  if (!lead_) return;
  ValidationFigures f, k;
  {
    // The live network behind the seam eval uses (its constructor puts the
    // network in eval mode; training resumes in train mode below).
    PredictorOptions po;
    po.batch_size = o_.batch_size;
    // The bare network, one pass per proxy: val.csv follows what training
    // changes, comparable across runs and with earlier val.csv files.
    po.tta = TestTimeAugmentation::none();
    Predictor predictor(LoadedModel{net_, o_.network, model_info_from_training(o_), "", "training"},
                        body_dev_, device_, po);
    f = validate(predictor, val_);
    k = validate(predictor, val_clean_);
  }
  net_->train();
  const double pve = f.pve_t_sc_mm, mpjpe = f.mpjpe_sc_mm;
  // Column order: kValCsvHeader.
  val_log_->row(str_cat(s, ",", pve, ",", mpjpe, ",", f.mean_shape_pve_t_sc_mm, ",", f.pa_mpjpe_mm,
                        ",", f.orient_median_deg, ",", f.orient_mean_deg, ",", k.pve_t_sc_mm, ",",
                        k.mpjpe_sc_mm, ",", k.pa_mpjpe_mm, ",", k.orient_median_deg, ",",
                        k.orient_mean_deg));
  curves_.val_step.push_back(double(s));
  for (int set = 0; set < 2; ++set) {
    const ValidationFigures& v = set ? k : f;
    const double figs[4] = {v.pve_t_sc_mm, v.mpjpe_sc_mm, v.pa_mpjpe_mm, v.orient_median_deg};
    for (int j = 0; j < 4; ++j) curves_.val[set][j].push_back(figs[j]);
  }
  result_.final_pve_t_sc_mm = pve;
  result_.final_mpjpe_sc_mm = mpjpe;
  result_.mean_shape_pve_t_sc_mm = f.mean_shape_pve_t_sc_mm;
  result_.final_corrupted = f;
  result_.final_clean = k;
  spdlog::info(
      "step {}: validation PVE-T-SC {:.1f} mm (mean-shape baseline {:.1f} mm, {:+.0f} %), "
      "MPJPE-SC {:.1f} mm, PA-MPJPE {:.1f} mm, orientation {:.1f}° median ({} samples); "
      "clean: PVE-T-SC {:.1f}, MPJPE-SC {:.1f}, PA-MPJPE {:.1f} mm, orientation {:.1f}°",
      s, pve, f.mean_shape_pve_t_sc_mm, 100.0 * (pve / f.mean_shape_pve_t_sc_mm - 1.0), mpjpe,
      f.pa_mpjpe_mm, f.orient_median_deg, o_.val_samples, k.pve_t_sc_mm, k.mpjpe_sc_mm,
      k.pa_mpjpe_mm, k.orient_median_deg);
}

// Forward and backward over this rank's micro-batches: gradients of loss/M
// accumulate; BatchNorm statistics are averaged over the micro-batches (each
// starts from the same state), as they are over ranks in all_reduce_step.
void TrainRun::forward_micro_batches(StepTerms& t, synth::SynthBatch& batch) {
  std::vector<torch::Tensor> bn_start, bn_sum;
  if (micro_ > 1) {
    for (auto& b : float_buffers_) bn_start.push_back(b.detach().clone());
    for (auto& b : other_buffers_) bn_start.push_back(b.detach().clone());
  }
  const uint64_t seed = static_cast<uint64_t>(o_.runtime.seed);
  for (int m = 0; m < micro_ && t.finite; ++m) {
    if (m > 0) {
      torch::NoGradGuard no_grad;
      size_t k = 0;
      for (auto& b : float_buffers_) b.copy_(bn_start[k++]);
      for (auto& b : other_buffers_) b.copy_(bn_start[k++]);
    }
    const Timer t0;
    if (!producers_[m]->next(batch)) {
      t.exhausted = true;
      return;
    }
    data_wait_ += t0.seconds();
    const bool async = device_.is_cuda();  // the producer pinned the batch
    Targets targets{batch.pose.to(device_, async), batch.betas.to(device_, async),
                    batch.global_orient.to(device_, async), batch.joints2d.to(device_, async),
                    batch.visibility.to(device_, async)};
    auto pred = net_->forward(batch.proxy.to(device_, async));
    const uint64_t g = stream_of(rank_, micro_, m);
    const uint64_t sd = g == 0 ? seed : derive_seed(seed, stream_id("loss-stream"), g);
    auto loss_gen = make_cpu_generator(sd, stream_id("loss"), static_cast<uint64_t>(step_));
    auto terms = compute_objective(pred, targets, *body_dev_, o_.loss, loss_gen);
    // One device-to-host copy for the kTerms scalars (one sync on CUDA, not one each).
    const auto host = [&] {
      torch::NoGradGuard no_grad;
      return torch::stack({terms.total, terms.nll, terms.glob, terms.j2d, terms.vert, terms.j3d})
          .to(torch::kCPU, torch::kFloat64);
    }();
    const double* v = host.data_ptr<double>();
    if (!std::isfinite(v[0])) {
      t.finite = false;
      t.bad_terms = str_cat("total ", v[0], ", nll ", v[1], ", glob ", v[2], ", 2D ", v[3],
                            ", vertex ", v[4], ", 3D joints ", v[5], world_ > 1 ? str_cat(", rank ", rank_) : std::string());
      break;
    }
    for (int i = 0; i < kTerms; ++i) t.sum[i] += v[i];
    (micro_ > 1 ? terms.total / double(micro_) : terms.total).backward();
    if (micro_ > 1) {
      torch::NoGradGuard no_grad;
      for (size_t i = 0; i < float_buffers_.size(); ++i) {
        if (m == 0) {
          bn_sum.push_back(float_buffers_[i].detach().clone());
        } else {
          bn_sum[i].add_(float_buffers_[i]);
        }
      }
    }
  }
  if (micro_ > 1 && t.finite) {
    torch::NoGradGuard no_grad;
    for (size_t i = 0; i < float_buffers_.size(); ++i) float_buffers_[i].copy_(bn_sum[i] / micro_);
  }
}

// Averages gradients, BatchNorm statistics and loss terms over the ranks and
// shares the stop and non-finite flags; alone, averages the terms over the
// micro-batches.
void TrainRun::all_reduce_step(StepTerms& t) {
  if (!group_) {
    for (double& x : t.sum) x /= micro_;
    return;
  }
  // One all-reduce per step: [grads | BN statistics | kTerms loss terms |
  // stop flag | non-finite flag].
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> grads;
  for (auto& p : params_) {
    if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
    if (!t.finite) p.mutable_grad().zero_();
    grads.push_back(p.mutable_grad());
  }
  std::vector<float> tail_host(t.sum, t.sum + kTerms);
  tail_host.push_back(g_stop.load() ? 1.0f : 0.0f);
  tail_host.push_back(t.finite ? 0.0f : 1.0f);
  auto buf = torch::cat({flatten_to_buffer(grads), flatten_to_buffer(float_buffers_),
                         torch::tensor(tail_host).to(device_)});
  group_->all_reduce_sum(buf);
  const int64_t ng = buf.numel() - (kTerms + 2);
  auto tail = buf.slice(0, ng).cpu();
  stop_all_ = tail[kTerms].item<float>() > 0;
  if (tail[kTerms + 1].item<float>() > 0 && t.finite) {
    t.finite = false;
    t.bad_terms = "on another rank";
  }
  if (t.finite) {
    buf.slice(0, 0, ng).div_(double(world_));
    auto body_part = buf.slice(0, 0, ng);
    std::vector<torch::Tensor> state = grads;
    state.insert(state.end(), float_buffers_.begin(), float_buffers_.end());
    unflatten_from_buffer(body_part, state);
    for (int i = 0; i < kTerms; ++i) t.sum[i] = tail[i].item<float>() / world_;
  }
}

// Gradient clipping, the step's learning rate, the Adam step.
void TrainRun::update_weights() {
  if (o_.optim.grad_clip > 0) {
    torch::nn::utils::clip_grad_norm_(net_->parameters(), o_.optim.grad_clip);
  }
  const double lr = o_.optim.lr_at(step_, o_.steps);
  for (auto& g : opt_->param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
  opt_->step();
}

// A metrics.csv row, the loss curves and the progress bar (lead rank).
void TrainRun::log_step(const StepTerms& t) {
  const double elapsed = window_.seconds();
  const int64_t samples_per_step = int64_t(o_.batch_size) * micro_ * world_;
  const double sps = window_steps_ * samples_per_step / std::max(elapsed, 1e-9);
  const double total = t.sum[0];
  std::string row = str_cat(step_);
  for (int i = 0; i < kTerms; ++i) row += str_cat(",", t.sum[i]);
  metrics_->row(str_cat(row, ",", o_.optim.lr_at(step_ - 1, o_.steps), ",", sps, ",",
                        1000.0 * data_wait_ / window_steps_));
  curves_.step.push_back(double(step_));
  for (int i = 0; i < kTerms; ++i) curves_.term[i].push_back(t.sum[i]);
  bar_->set_postfix(fmt::format("loss {:.3f} | {:.1f} samples/s", total, sps));
  window_.reset();
  window_steps_ = 0;
  data_wait_ = 0;
}

// The step loop: until the last step, a stop request or the data run out;
// logs, validates, plots and checkpoints on their schedules.
void TrainRun::run_steps() {
  if (lead_) {
    bar_ = std::make_unique<ProgressBar>(o_.steps, "train");
    bar_->skip(step_);  // a resumed run's rate and ETA count only this process's steps
  }
  window_.reset();
  synth::SynthBatch batch;
  while (step_ < o_.steps) {
    if (group_ ? stop_all_ : g_stop.load()) {
      spdlog::warn("stop requested at step {}: saving a checkpoint", step_);
      checkpoint(step_);
      result_.interrupted = true;
      break;
    }
    opt_->zero_grad();
    StepTerms t;
    forward_micro_batches(t, batch);
    if (t.exhausted) break;
    all_reduce_step(t);
    if (!t.finite) {
      const std::string msg = str_cat(
          "step ", step_, ": loss is not finite (", t.bad_terms,
          "); stopping. Last good checkpoint: ",
          result_.last_checkpoint.empty() ? std::string("none") : result_.last_checkpoint);
      spdlog::error("{}", msg);
      if (bar_) bar_->finish();
      fail(msg);
    }
    update_weights();
    ++step_;
    ++window_steps_;
    if (bar_) bar_->tick();
    result_.last_step = step_;

    if (lead_ && (step_ % o_.log_every == 0 || step_ == o_.steps)) log_step(t);
    if (o_.val_every > 0 && step_ % o_.val_every == 0) run_validation(step_);
    if (lead_ && step_ % o_.plot_every == 0) plot_curves(out_dir_, curves_, o_.loss);
    if (step_ % o_.checkpoint_every == 0 || step_ == o_.steps) checkpoint(step_);
  }
  if (bar_) bar_->finish();
}

// The ranks must end with identical weights: compare with rank 0's.
void TrainRun::check_ranks_agree() {
  torch::NoGradGuard no_grad;
  std::vector<torch::Tensor> state = params_;
  state.insert(state.end(), float_buffers_.begin(), float_buffers_.end());
  auto mine = flatten_to_buffer(state);
  auto lead_copy = mine.clone();
  group_->broadcast(lead_copy, 0);
  auto diff = (mine - lead_copy).abs().max().to(torch::kFloat64).reshape({1});
  group_->all_reduce_max(diff);
  result_.rank_divergence = diff.item<double>();
  spdlog::info("distributed: ranks end with a max parameter difference of {:.3g}",
               result_.rank_divergence);
  MSHAPE_CHECK(result_.rank_divergence == 0.0,
               "distributed: ranks diverged (max parameter difference ", result_.rank_divergence,
               ")");
}

// A last validation (unless this step already has one: a val_every step, or
// a finished run resumed again, whose val.csv holds it), the plots, the
// ranks' agreement check.
void TrainRun::finish() {
  const bool have_row = !curves_.val_step.empty() && curves_.val_step.back() == double(step_);
  if (!result_.interrupted && !have_row) run_validation(step_);
  if (lead_) plot_curves(out_dir_, curves_, o_.loss);
  if (group_) check_ranks_agree();
  spdlog::info("{} at step {}; checkpoint {}", result_.interrupted ? "stopped" : "finished", step_,
               result_.last_checkpoint.empty() ? std::string("none") : result_.last_checkpoint);
}

}  // namespace

TrainResult train(const TrainOptions& options, const std::string& out_dir, bool resume,
                  const DistributedOptions& dist) {
  options.check();
  dist.check();
  g_stop.store(false);
  TrainRun run(options, out_dir, dist);
  run.build_model(resume);
  run.sync_ranks_at_start();
  run.open_data();
  run.open_logs();
  run.run_steps();
  run.finish();
  return run.result();
}
}  // namespace mshape::pipeline
