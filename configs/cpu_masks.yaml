# configs/cpu.yaml with the embedded front end's segmentation errors
# (issue #14 point 6): synth.augment.mask reproduces, on the exact training
# silhouettes, what `bench masks --resolution 96` measured of the selfie
# segmenter's masks on 200 photo-like renders (IoU median 0.972, p10 0.926;
# ragged edges ±1 proxy pixel on every image, holes on 7 %, background blobs on
# 2 %). The sizes (sigma_*, threshold_*, holes.size, blobs.size) are the
# MaskErrorOptions defaults; only the probabilities are set here. Measured:
# docs/detectors.md "How the embedded masks differ from exact ones".
#   build/bin/train --config configs/cpu_masks.yaml --out runs/cpu_masks
base: cpu.yaml
synth:
  augment:
    mask:
      boundary_prob: 1.0
      holes: {prob: 0.07}
      blobs: {prob: 0.03}
