# The paper's setting (Sec. 4 and supplementary tables): 256² proxies, batch
# 120, Adam 1e-4. "100 epochs" of the pose training sets (UP-3D + 3DPW + H36M
# S1,5,6,7,8 poses, ~ 90k poses) is 100 x 90k / 120 ≈ 75k iterations.
# Needs a GPU; every synthetic-data probability is the paper's default.
runtime:
  device: auto
synth:
  resolution: 256
  shape_var: 2.25
batch_size: 120
steps: 75000
optim:
  lr: 1.0e-4
loss:
  num_samples: 8
data_workers: 8
checkpoint_every: 1000
val_every: 2500
val_samples: 1000
