# The retraining run of issue #14 (point 8): every data and objective change
# of the issue at once, at full length, from the default checkpoint's weights.
# Not a controlled comparison (docs/training.md tabulates the one-change runs);
# the question it answers is whether the new recipe, given the time the
# default checkpoint's stage 2 had (20k steps at 96²), beats it on the fixed
# synthetic evaluation set and in the demo's fit with the embedded front end.
#  - poses: the in-the-wild sampler (configs/cpu_wild.yaml);
#  - framing: the front end's person box x 1.2 with jitter, and self-occlusion
#    visibility (configs/cpu_framed.yaml);
#  - the front end's behaviour: self-hidden joints drawn into the input with
#    the measured 0.875, segmentation errors with the measured probabilities
#    (configs/cpu_masks.yaml; docs/detectors.md);
#  - objective: λ_glob 30, λ_2D 300 (orientation learnt; docs/training.md "Loss
#    balance") and the vertex-space shape term λ_vertex 30 (which kept shape
#    a little better under those weights).
#   build/bin/train --config configs/cpu_96_retrain.yaml --out runs/cpu_96_retrain
# Its result (17,000 steps: the 20k cosine was cut at step 11,017) is the default
# checkpoint since session 10, so init_weights below now names stage 3 itself; to
# repeat the run from stage 2: git show e62e311:data/checkpoints/default.pt >
# /tmp/stage2.pt and --set init_weights=/tmp/stage2.pt (docs/training.md).
base: cpu_96.yaml
init_weights: data/checkpoints/default.pt
loss:
  lambda_glob: 30
  lambda_2d: 300
  lambda_vertex: 30
synth:
  pose_sampler:
    family_weights: [0.10, 0.10, 0.08, 0.08, 0.06, 0.08, 0.07, 0.05, 0.06, 0.06, 0.07, 0.12, 0.07]
    mirror_probability: 0.5
    min_std: 0.06
  framing:
    enabled: true
    bbox_scale: 1.2
    scale_jitter: 0.2
    centre_jitter: 5.0
  augment:
    visibility_own_part: true
    self_hidden_input_prob: 0.875
    mask:
      boundary_prob: 1.0
      holes: {prob: 0.07}
      blobs: {prob: 0.03}
