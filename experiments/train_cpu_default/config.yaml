task_name: train
sweep_epochs:
  short: 50
  long: 150
tags:
- dev
seed: 42
train: true
test: true
torch_threads: auto
ckpt_path: null
init_from: null
freeze: null
resume: null
keypoints:
  names:
  - right_rear_leg
  - right_front_leg
  - hip
  - neck
  - left_front_leg
  - left_rear_leg
  flip_permutation:
  - 5
  - 4
  - 2
  - 3
  - 1
  - 0
target:
  form: reference
  eps: 10.0
data:
  _target_: semkp.data.KeypointDataModule
  _recursive_: false
  split: ${split}
  aug: ${aug}
  target: ${target}
  keypoints: ${keypoints}
  batch_size: 4
  eval_batch_size: null
  train_points: 8192
  num_workers: 2
  seed: ${oc.select:seed,0}
  pin_memory: false
  test_curve: 0
  source:
    generator:
      cameras:
        top:
        - 9
        right_lower:
        - 3
        - 4
        - 11
        - 12
        right_upper:
        - 0
        - 1
        - 2
        - 10
        left_lower:
        - 7
        - 8
        - 15
        - 16
        left_upper:
        - 5
        - 6
        - 13
        - 14
      version: 5
      seed: 0
      n_points: 20000
      cohorts:
        train: 274
        test: 136
      animal:
        size_correlation: 0.6
        spread: 0.35
        clip_margin: 0.1
        hip_keypoint_behind: 0.15
        neck_base_arc: 0.24
        hip_height:
        - 1.3
        - 1.14
        - 1.45
        withers_ratio:
        - 0.97
        - 0.95
        - 1.0
        body_length:
        - 1.45
        - 1.3
        - 1.6
        chest_depth:
        - 0.66
        - 0.62
        - 0.75
        rib_width:
        - 0.65
        - 0.55
        - 0.75
        hip_width:
        - 0.48
        - 0.42
        - 0.58
        shoulder_width:
        - 0.45
        - 0.38
        - 0.53
        forearm_diameter:
        - 0.14
        - 0.11
        - 0.17
        cannon_diameter:
        - 0.07
        - 0.06
        - 0.08
        neck_length:
        - 0.45
        - 0.35
        - 0.55
        neck_diameter:
        - 0.4
        - 0.32
        - 0.5
        head_length:
        - 0.48
        - 0.42
        - 0.53
        head_width:
        - 0.22
        - 0.18
        - 0.25
        belly_sag:
        - 0.04
        - 0.0
        - 0.08
        hump_probability: 0.2
        hump_height:
        - 0.05
        - 0.1
        tail_probability: 0.95
      posture:
        leg_swing: 17.5
        leg_spread: 0.05
        neck_pitch: 40.0
        neck_pitch_center: 0.0
        neck_yaw: 10.0
        yaw: 15.0
        lateral_offset: 0.05
        forward_offset: 0.08
        gait_coupling: 0.0
      rig:
        race_center_x: 0.85
        race_width: 0.84
        floor_z: -1.2
        animal_y: 0.425
        center_y: 0.45
        camera_spacing: 0.37
        side_x: 0.93
        lower_z: -0.33
        lower_pitch: 0.0
        upper_z: 0.42
        upper_pitch: 25.0
        top_z: 0.95
        top_y: 0.4
        kickboard_height: 0.45
        rail_z: 0.45
        box_margin: 0.015
        floor_margin: 0.03
        box_y:
        - -0.5
        - 1.18
        depth_clamp_margin: 0.15
        depth_clamp_margin_upper: 0.0
      collection:
        scans_per_collection: 0
        build_rotation: 1.0
        build_translation: 0.01
        residual_rotation: 0.12
        residual_translation: 0.0016
        kick_probability: 0.03
        kick_rotation: 1.0
        kick_translation: 0.01
        kick_onset: 200
        lower_z: 0.015
        lower_z_follow: 1.0
        box_y: 0.02
        scan_box_y: 0.06
        depth_clamp_margin: 0.0
        noise_scale: 0.15
        hole_scale: 0.3
        flying_scale: 0.3
        missing_frame_max: 0.01
        population_shift: 0.03
        hump_shift: 0.05
        tail_shift: 0.03
        posture_scale: 0.15
      sensor:
        width: 424
        height: 240
        focal_848: 426.0
        noise_focal_px: 426.0
        baseline: 0.05
        subpixel: 0.08
        min_range: 0.17
        max_range: 3.0
        grazing:
        - 78.0
        - 89.0
        patch_fraction: 0.03
        patch_cell: 12
        pixel_dropout_side: 0.0
        pixel_dropout_top: 0.6
        edge_jump: 0.04
        flying_probability: 0.3
        flying_max_trail: 0.6
        missing_frame_probability: 0.0
      filter:
        max_points: 60000
        ror_radius: 0.02
        ror_min_neighbors: 4
        sor_k: 8
        sor_std_ratio: 2.0
        max_keypoint_gap: 0.02
      preprocess:
        max_snap_distance: 0.05
        t_coef: 1.0
        target_form: reference
        eps: 10.0
    kind: synthetic
    cache_dir: null
    n_jobs: 2
split:
  n_train: null
  val_fraction: 0.1
  seed: 0
aug:
  calibration:
    enabled: true
    rotation_sigma: 0.03
    translation_sigma: 0.02
  dropout:
    enabled: true
    keep_prob: 0.95
  scale:
    enabled: true
    sigma: 0.1
  flip:
    enabled: true
    prob: 0.5
  shear_sideway:
    enabled: true
    theta_sigma: 0.15707963267948966
  shear_forward:
    enabled: true
    theta_sigma: 0.15707963267948966
  strays:
    enabled: false
    max_share: 0.01
  cut:
    enabled: false
    prob: 0.5
    depth:
    - 0.0
    - 0.3
backbone:
  _target_: semkp.models.PointNet2
  out_channels: 6
  npoint:
  - 1024
  - 256
  - 64
  - 16
  radius:
  - 0.1
  - 0.2
  - 0.4
  - 0.8
  nsample:
  - 32
  - 32
  - 32
  - 32
  sa_mlps:
  - - 32
    - 32
    - 64
  - - 64
    - 64
    - 128
  - - 128
    - 128
    - 256
  - - 256
    - 256
    - 512
  fp_mlps:
  - - 256
    - 256
  - - 256
    - 256
  - - 256
    - 128
  - - 128
    - 128
    - 128
  head:
  - 128
  dropout: 0.5
  width: 0.5
  output_activation: sigmoid
  xyz_features: false
  fps: auto
  search: cpu
  workers: 1
optim:
  optimizer:
    _target_: torch.optim.AdamW
    _partial_: true
    lr: 0.001
    weight_decay: 0.0001
  scheduler:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: 40
model:
  _target_: semkp.module.KeypointModule
  optimizer: ${optim.optimizer}
  scheduler: ${optim.scheduler}
  keypoint_names: ${keypoints.names}
  image_every_n_epochs: 5
  log_cloud: true
  pck_cm:
  - 5.0
  - 10.0
  refine_radius: 0.03
  test_mirror: true
  shape_decoder: true
  scheduler_interval: epoch
callbacks:
  model_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: epoch_{epoch:03d}
    monitor: val/kp_rmse
    mode: min
    save_last: false
    auto_insert_metric_name: false
  lr_monitor:
    _target_: lightning.pytorch.callbacks.LearningRateMonitor
    logging_interval: epoch
  last_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: last
    monitor: null
    save_top_k: 1
    every_n_epochs: 1
    enable_version_counter: false
logger:
  tensorboard:
    _target_: semkp.loggers.TensorBoardLogger
    save_dir: ${paths.output_dir}/tensorboard
    name: null
    version: ''
    default_hp_metric: false
  csv:
    _target_: semkp.loggers.CSVLogger
    save_dir: ${paths.output_dir}
    name: csv
    version: ''
trainer:
  _target_: lightning.pytorch.Trainer
  default_root_dir: ${paths.output_dir}
  min_epochs: 1
  max_epochs: 40
  accelerator: cpu
  devices: 1
  check_val_every_n_epoch: 1
  log_every_n_steps: 10
  deterministic: false
  enable_model_summary: true
paths:
  root_dir: ${oc.env:PROJECT_ROOT,.}
  log_dir: ${paths.root_dir}/logs
  output_dir: ${hydra:runtime.output_dir}
  cache_dir: ${oc.env:SEMKP_CACHE,${oc.env:HOME}/.cache/semkp}
