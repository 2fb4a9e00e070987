# A λ_vertex branch (an experiment, not in the default checkpoint's lineage):
# continue the 96² network of configs/cpu_96.yaml
# (stage 2, run folder runs/cpu_96) with the vertex-space shape term
# (loss.lambda_vertex, model/losses.h): the NLL weighs every β unit alike,
# while PVE-T-SC is dominated by β1..β4 of the open body model.
#   build/bin/train --config configs/cpu_96_vertex.yaml --out runs/cpu_96_vertex
base: cpu_96.yaml
init_weights: runs/cpu_96
steps: 18000
optim:
  lr: 1.5e-4
loss:
  lambda_vertex: 10
