# Resolved configuration: every field, defaults included.
# hash: f96122b324907ff3
runtime:
  threads: 2
  blas_threads: 1
  device: "auto"
  seed: 0
  log_level: "info"
  keep_freed_memory: true
  autocast: "off"  # one of: off, bf16
body_model: "data/body_models/open_body_neutral.npz"
init_weights: "runs/s11/j10.pt"
network:
  encoder:
    in_channels: 18
    width: 32
  head:
    hidden: 512
    num_pose: 69
    num_betas: 10
    rotation: "axis_angle"  # one of: axis_angle, 6d
    init_scale: 0.9
loss:
  lambda_glob: 30.0
  lambda_2d: 300.0
  lambda_shape: 20.0
  lambda_vertex: 30.0
  lambda_joints3d: 10.0
  num_samples: 4
  j2d_on: "samples"  # one of: samples, mean
optim:
  lr: 1e-04
  weight_decay: 0.0
  grad_clip: 0.0
  schedule: "cosine"  # one of: constant, cosine
  final_lr_factor: 0.01
  warmup_steps: 100
synth:
  seed: 10
  resolution: 128
  supersample: 4
  num_betas: 10
  shape_var: 2.25
  vertex_noise: 0.01
  heatmap_sigma: 4.0
  heatmap_truncate: 4.0
  pose_source: "sampler"  # one of: sampler, npz
  pose_sampler:
    family_weights: [0.1, 0.1, 0.08, 0.08, 0.06, 0.08, 0.07, 0.05, 0.06, 0.06, 0.07, 0.12, 0.07]
    jitter: 0.12
    mirror_probability: 0.5
    min_std: 0.06
    global_orient:
      yaw_min: -3.141592653589793
      yaw_max: 3.141592653589793
      pitch_std: 0.15
      roll_std: 0.1
  pose_npz:
    path: ""
    keep_global_orient: false
    global_orient_frame: "camera"  # one of: camera, body
    global_orient:
      yaw_min: -3.141592653589793
      yaw_max: 3.141592653589793
      pitch_std: 0.15
      roll_std: 0.1
  camera:
    t_mean: [0.0, -0.2, 2.5]
    t_var: [0.05, 0.05, 0.25]
    min_depth: 1.0
    focal_length: 300.0
  crop:
    crop_prob: 0.3
    crop_zoom_min: 1.0
    crop_zoom_max: 1.6
    crop_shift: 0.25
    extreme_crop_prob: 0.1
    extreme_zoom_min: 1.6
    extreme_zoom_max: 3.0
    extreme_jitter: 0.1
  framing:
    enabled: true
    bbox_scale: 1.2
    scale_jitter: 0.2
    centre_jitter: 5.0
  augment:
    part_occlusion_prob: 0.1
    occlusion_box_prob: 0.5
    occlusion_box_size: 48.0
    half_image_prob: 0.05
    joint_removal_prob: 0.1
    joint_noise: 8.0
    lr_swap_prob: 0.1
    visibility_radius: 8
    visibility_min_pixels: 50.0
    visibility_own_part: true
    self_hidden_input_prob: 0.875
    mask:
      boundary_prob: 1.0
      sigma_min: 0.005
      sigma_max: 0.009
      threshold_min: 0.42
      threshold_max: 0.55
      threshold_noise: 0.09
      holes:
        prob: 0.07
        max_count: 1
        size: 0.1
      blobs:
        prob: 0.03
        max_count: 1
        size: 0.08
batch_size: 32
micro_batches: 1
steps: 6000
data_workers: 1
prefetch: 4
log_every: 20
plot_every: 200
checkpoint_every: 500
keep_checkpoints: 3
val_every: 6000
val_samples: 512
