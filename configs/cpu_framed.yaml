# configs/cpu.yaml with inference-like framing and self-occlusion visibility
# (issue #14, points 4 and 5), for the retraining of the default checkpoint:
#  - synth.framing: every training proxy is cropped to the person's box
#    (silhouette + COCO joints) x bbox_scale 1.2, the front end's own rule
#    (encoding::person_crop, encoding/framing.h), with bbox_scale jitter U(±0.2)
#    and centre jitter U(±5 px at 256²), before the paper's crops (zoom/shift,
#    extreme crops, kept) and the occlusion augmentations;
#  - synth.augment.visibility_own_part: a joint is visible only if its own
#    body part is seen near it (an elbow behind the torso is not).
# Both are off in cpu.yaml (the committed checkpoint's data). Measured effect
# on 512 samples: docs/synthetic_data.md ("Framing", "Visibility ω").
#   build/bin/train --config configs/cpu_framed.yaml --out runs/cpu_framed
base: cpu.yaml
synth:
  framing:
    enabled: true
    bbox_scale: 1.2
    scale_jitter: 0.2
    centre_jitter: 5.0
  augment:
    visibility_own_part: true
