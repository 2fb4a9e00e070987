# The recipe after session 18 (docs/training.md "A 3D joint term"): the retraining recipe at
# 128² proxies, continued from a trained model at 1e-4 with the body-frame 3D joint term at
# λ 10. One block of fine-tuning; chain blocks with a new `synth.seed` and `init_weights` set to
# the previous block's exported model:
#   build/bin/train --config configs/cpu_128_j3d.yaml --out runs/j3d_a
#   build/bin/export_model --checkpoint runs/j3d_a --out runs/j3d_a.pt --fp16
#   build/bin/train --config configs/cpu_128_j3d.yaml --out runs/j3d_b \
#       --set init_weights=runs/j3d_a.pt --set synth.seed=11
# 6,000 steps take ~41 min with --set runtime.threads=1 and two runs side by side on the 2-core
# machine; ~27 min for one run on two threads.
base: cpu_96_retrain.yaml
init_weights: data/checkpoints/default.pt
steps: 6000
val_every: 6000
checkpoint_every: 500
optim:
  lr: 1.0e-4
  warmup_steps: 100
synth:
  resolution: 128
  seed: 10
loss:
  lambda_joints3d: 10
