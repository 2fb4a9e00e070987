#pragma once
// The training loop of the paper's model on synthetic proxies (Sec. 3.4, 4):
// Adam on L = L_NLL + λ_glob L_glob + λ_2D L_2D, batches streamed from the
// synthetic generator (lib/synth), periodic validation on a fixed synthetic
// set, atomic checkpoints and exact resumption.
//
// Output folder layout:
//   config.yaml          resolved config (every key, defaults included)
//   log.txt              the run's log
//   metrics.csv          step, losses, learning rate, samples/s, data wait
//   val.csv              step, then per validation set (kValCsvHeader): PVE-T-SC,
//                        MPJPE-SC, PA-MPJPE (mm), global-orientation error
//                        (degrees, median and mean), and PVE-T-SC of the mean
//                        shape (trivial baseline)
//   loss.png, val.png    loss and validation curves, redrawn every `plot_every` steps
//   checkpoints/step_XXXXXXXX.pt   model + optimiser + step + config hash
//   checkpoints/latest   name of the newest checkpoint (written atomically)
//
// Reproducibility: batch b holds samples [b·B, (b+1)·B) of the seeded
// generator, and the reparameterisation noise of step k comes from a
// generator seeded by (seed, "loss", k). A checkpoint therefore needs no RNG
// state beyond the step, and --resume continues bit for bit.
//
// Streams: micro-batch m of rank r reads stream g = r·micro_batches + m;
// stream 0 is the single-process stream (synth.seed as given), stream g > 0
// derives its data and noise seeds from g. Hence W ranks with micro_batches 1
// train the same trajectory (to rounding) as one process with micro_batches W.
//
// Distributed runs: only rank 0 writes the config, CSVs, plots and
// checkpoints and validates; rank R > 0 logs to log_rank<R>.txt in the same
// folder. --resume reads out_dir/checkpoints on every rank (same machine or
// a shared filesystem). A stop request or non-finite loss on any rank stops
// every rank at the same step.

#include <cstdint>
#include <string>

#include "body/default_model.h"
#include "core/options.h"
#include "core/runtime.h"
#include "model/head.h"
#include "model/losses.h"
#include "pipeline/distributed.h"
#include "synth/generator.h"

namespace mshape::pipeline {

// Learning-rate schedule (OptimOptions::schedule).
enum class LrSchedule { kConstant, kCosine };
MSHAPE_ENUM_NAMES(LrSchedule, {LrSchedule::kConstant, "constant"}, {LrSchedule::kCosine, "cosine"})

struct OptimOptions {
  double lr = 1e-4;  // Adam (paper)
  double weight_decay = 0.0;
  double grad_clip = 0.0;  // max global grad norm; 0 = off
  // Learning-rate schedule over `steps`: constant (paper) or cosine
  // (lr·[f + (1 − f)·(1 + cos(π·s/steps))/2], f = final_lr_factor), after
  // `warmup_steps` of linear warm-up from 0 (both schedules).
  LrSchedule schedule = LrSchedule::kConstant;
  double final_lr_factor = 0.01;
  int64_t warmup_steps = 0;
  void visit(OptionsVisitor& v) {
    v.field("lr", lr);
    v.field("weight_decay", weight_decay);
    v.field("grad_clip", grad_clip);
    v.field("schedule", schedule);
    v.field("final_lr_factor", final_lr_factor);
    v.field("warmup_steps", warmup_steps);
  }
  void check() const;
  // The learning rate of step `step` (0-based) of a run of `steps` steps.
  double lr_at(int64_t step, int64_t steps) const;
};

struct TrainOptions {
  RuntimeOptions runtime;
  std::string body_model = body::kDefaultBodyModelPath;  // SMPL-format npz
  // Start from these weights instead of a random initialisation (fine-tuning,
  // e.g. at a higher resolution): a model file, a training checkpoint or a run
  // folder (pipeline/model_file.h). The architecture must match `network`;
  // the optimiser starts fresh. Ignored on --resume (the checkpoint wins).
  std::string init_weights;
  model::NetworkOptions network;
  model::LossOptions loss;
  OptimOptions optim;
  synth::SynthOptions synth;
  int batch_size = 32;  // per micro-batch and rank
  // Gradient accumulation: each step averages the gradients (and BatchNorm
  // statistics) of this many batches, each from its own synthetic stream, so
  // one process reproduces a multi-process run (world W, micro_batches 1)
  // with micro_batches W. Effective batch = batch_size x micro_batches x W.
  int micro_batches = 1;
  int64_t steps = 1000;
  int data_workers = 1;      // synthetic-data worker threads
  int prefetch = 4;          // batches generated ahead
  int64_t log_every = 10;    // metrics.csv row and progress postfix
  int64_t plot_every = 100;  // loss.png redraw
  int64_t checkpoint_every = 500;
  int keep_checkpoints = 3;  // newest K kept
  int64_t val_every = 500;   // 0 = only at the end
  int val_samples = 256;
  void visit(OptionsVisitor& v) {
    v.field("runtime", runtime);
    v.field("body_model", body_model);
    v.field("init_weights", init_weights);
    v.field("network", network);
    v.field("loss", loss);
    v.field("optim", optim);
    v.field("synth", synth);
    v.field("batch_size", batch_size);
    v.field("micro_batches", micro_batches);
    v.field("steps", steps);
    v.field("data_workers", data_workers);
    v.field("prefetch", prefetch);
    v.field("log_every", log_every);
    v.field("plot_every", plot_every);
    v.field("checkpoint_every", checkpoint_every);
    v.field("keep_checkpoints", keep_checkpoints);
    v.field("val_every", val_every);
    v.field("val_samples", val_samples);
  }
  void check() const;
};

// Validation (every val_every steps, on rank 0): two fixed synthetic sets of
// val_samples each from the seed derive_seed(synth.seed, "validation"):
// "corrupted" (the training augmentations, as before) and "clean" (the same
// bodies, poses and camera translations through synth::clean_options). Per
// set, of the mean prediction: PVE-T-SC (zero pose, predicted β vs true β),
// MPJPE-SC and PA-MPJPE (the body model's 24 posed joints, predicted β, θ, γ
// vs the true ones; eval/metrics.h), and the geodesic angle between the
// predicted and true global rotation R(γ) (eval::rotation_geodesic_error; body
// frame, equal to the camera-frame angle), median and mean over the set.
//
// val.csv columns, in order (read back on --resume; older runs' files have the
// first four only): the corrupted set's figures keep today's first columns.
constexpr const char* kValCsvHeader =
    "step,pve_t_sc_mm,mpjpe_sc_mm,mean_shape_pve_t_sc_mm,pa_mpjpe_mm,orient_median_deg,"
    "orient_mean_deg,clean_pve_t_sc_mm,clean_mpjpe_sc_mm,clean_pa_mpjpe_mm,"
    "clean_orient_median_deg,clean_orient_mean_deg";

struct ValidationFigures {
  double pve_t_sc_mm = -1;  // -1: not measured
  double mpjpe_sc_mm = -1;
  double pa_mpjpe_mm = -1;
  double orient_median_deg = -1;
  double orient_mean_deg = -1;
  double mean_shape_pve_t_sc_mm = -1;  // the trivial baseline (β = 0) on the same set
};

struct TrainResult {
  int64_t last_step = 0;          // steps completed
  std::string last_checkpoint;    // path, "" if none was written
  bool interrupted = false;       // stopped by SIGINT/SIGTERM (checkpoint saved)
  // Last validation figures of THIS call, corrupted set (-1: none; a finished
  // run resumed again takes no step and re-validates nothing: val.csv has them).
  double final_pve_t_sc_mm = -1;
  double final_mpjpe_sc_mm = -1;
  double mean_shape_pve_t_sc_mm = -1;  // the trivial baseline (β = 0) on the same set
  ValidationFigures final_corrupted, final_clean;  // every figure of the last validation
  // Distributed: max |parameter - rank 0's| at the end (0 = the ranks are in sync).
  double rank_divergence = -1;
};

// Trains according to `options`, writing into `out_dir`. With `resume`, loads
// out_dir/checkpoints/latest and continues from its step (the config hash
// must match, except for `steps`, the logging cadence, thread counts and the
// heap policy). Throws mshape::Error on bad inputs, and on a non-finite loss
// (after logging the step, the terms and the last good checkpoint, which is
// kept untouched).
TrainResult train(const TrainOptions& options, const std::string& out_dir, bool resume,
                  const DistributedOptions& dist = {});

// Installs SIGINT/SIGTERM handlers that ask a running train() to save a
// checkpoint and return (apps call this; tests may call request_stop()).
void install_stop_handlers();
void request_stop();

}  // namespace mshape::pipeline
