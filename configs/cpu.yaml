# The CPU recipe for this 2-core machine (target: about two hours of
# training). 64² proxies keep the ResNet-18 affordable on two cores; every
# augmentation keeps the paper's probability (sizes scale with resolution).
# Measured here (quiet machine): 64², batch 32 trains at ~145 samples/s on
# two threads at width 64 and ~330 at width 32; width 32 leaves room for
# the machine to do other work and still runs 30000 steps in about two hours.
runtime:
  threads: 2
  seed: 0
network:
  encoder:
    width: 32
synth:
  resolution: 64
  # Soft silhouettes (4x4 samples per pixel): at 64² most shape differences
  # are sub-pixel, and a 0/1 silhouette hides them (measured at step 2500:
  # 0/1 -0.4 %, soft -0.7 % vs the mean shape; docs/training.md).
  supersample: 4
batch_size: 32
steps: 30000
optim:
  lr: 3.0e-4  # the paper uses 1e-4 for ~9 M samples; this recipe sees ~1 M
loss:
  num_samples: 4
  # Measured at step 2500 (PVE-T-SC vs the mean-shape baseline's 15.4 mm):
  # λ_shape 1 (paper) 15.28 mm, λ_shape 20 14.10 mm.
  lambda_shape: 20
data_workers: 1
prefetch: 4
log_every: 20
plot_every: 200
checkpoint_every: 1000
keep_checkpoints: 3
val_every: 2500
val_samples: 512
