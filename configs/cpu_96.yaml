# Stage 2 of the CPU recipe: fine-tune the 64² network of configs/cpu.yaml
# (stage 1, run folder runs/cpu) at 96² proxies with a cosine learning-rate
# decay. At 64² a pixel is ~3.5 cm of body and most shape cues are
# sub-pixel; 96² costs ~2.6x per sample, so the 64² stage learns pose and
# coarse shape cheaply first. The encoder ends in global average pooling, so
# the same weights run at any resolution.
#   build/bin/train --config configs/cpu.yaml --out runs/cpu
#   build/bin/train --config configs/cpu_96.yaml --out runs/cpu_96
base: cpu.yaml
init_weights: runs/cpu
synth:
  resolution: 96
steps: 20000
optim:
  lr: 3.0e-4
  schedule: cosine
  final_lr_factor: 0.01
  warmup_steps: 200
val_every: 2000
