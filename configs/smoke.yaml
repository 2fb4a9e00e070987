# A few steps end to end (train, checkpoint, resume, validation); used by CI.
runtime:
  threads: 2
  seed: 1
network:
  encoder:
    width: 16
synth:
  resolution: 64
batch_size: 4
steps: 6
log_every: 1
plot_every: 3
checkpoint_every: 3
keep_checkpoints: 2
val_every: 3
val_samples: 8
loss:
  num_samples: 2
