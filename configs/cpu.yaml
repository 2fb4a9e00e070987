# The CPU recipe for this 2-core machine (target: about two hours of
# training). 64² proxies keep the ResNet-18 affordable on two cores; every
# augmentation keeps the paper's probability (sizes scale with resolution).
# Measured here: 64², width 64, batch 32 trains at ~145 samples/s on two
# threads (width 32: ~330), so 30000 steps of 32 take about two hours.
runtime:
  threads: 2
  seed: 0
synth:
  resolution: 64
batch_size: 32
steps: 30000
optim:
  lr: 1.0e-4
loss:
  num_samples: 4
data_workers: 1
prefetch: 4
log_every: 20
plot_every: 200
checkpoint_every: 1000
keep_checkpoints: 3
val_every: 2500
val_samples: 512
