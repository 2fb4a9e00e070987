# The second λ_vertex branch (an experiment, not the default checkpoint):
# continue the first (configs/cpu_96_vertex.yaml, run folder
# runs/cpu_96_vertex) with three times its vertex-space shape weight and a
# fresh cosine decay from 2e-4. Measured: validation PVE-T-SC 10.87 -> 10.75
# mm (docs/training.md, "Default checkpoint").
#   build/bin/train --config configs/cpu_96_vertex30.yaml --out runs/cpu_96_vertex30
base: cpu_96_vertex.yaml
init_weights: runs/cpu_96_vertex
steps: 16000
optim:
  lr: 2.0e-4
loss:
  lambda_vertex: 30
