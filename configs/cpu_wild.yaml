# configs/cpu.yaml with the in-the-wild pose sampler (issue #14, point 3), for
# the retraining of the default checkpoint: all 13 pose families (the five
# original ones keep 42 % of the draws), each sample mirrored left/right with
# p = 0.5, and a 0.06 rad floor on every body-pose dimension's spread (no
# near-deterministic dimension whose NLL term would get a 1/σ² weight).
# The values and the per-dimension spread before/after are in
# docs/synthetic_data.md ("Poses", "Spread floor"); the 64 poses of
# docs/images/pose_grid_wild.png come from this sampler.
#   build/bin/train --config configs/cpu_wild.yaml --out runs/cpu_wild
base: cpu.yaml
synth:
  pose_sampler:
    # standing, walking, sitting, reaching, crouching, running, lunge, kick,
    # squat, sitting_floor, twisting, arms_free, one_leg
    family_weights: [0.10, 0.10, 0.08, 0.08, 0.06, 0.08, 0.07, 0.05, 0.06, 0.06, 0.07, 0.12, 0.07]
    mirror_probability: 0.5
    min_std: 0.06
