# Generator of the embedded synthetic data set (semkp.synthetic): the default data of
# `semkp.train`. Every value is read by semkp/synthetic/config.py, which rejects unknown
# and missing keys. The whole node (resolved) is the cache key of ensure_synthetic.
# Lengths in metres, angles in degrees. Facts behind the numbers: docs/RIG.md.
defaults:
  - /cameras@cameras: rig17   # camera ids: the real rig's layout (conf/cameras/)
  - _self_

version: 5              # bump when the generator's output changes for the same config (5: the neck bends at its base)
seed: 0                 # with (cohort, animal index) it seeds every random draw
n_points: 20000         # points per scan after filtering (random subset)
cohorts:                # name -> number of animals; each cohort has its own calibration
  train: 274
  test: 136

animal:                 # shape: [mean, low, high]; a normal of sd spread * (high - low), clipped
  size_correlation: 0.6 # share of one common "frame size" factor among the length draws
  spread: 0.35          # sd as a share of the range: the herd fills docs/RIG.md's ranges (v3: 0.25)
  clip_margin: 0.1      # draws reach this share of the range past low and high (v3: 0)
  hip_keypoint_behind: 0.15  # annotation rule: the hip keypoint ~12 cm behind the hind-leg tops (v3: 0.10, 7.7 cm; real 16 cm, docs/RIG.md)
  neck_base_arc: 0.24   # the neck bends at its base and is annotated there, 22-24 cm ahead of the fore-leg tops at any head pitch (real raised head: 24 cm); v4: 0, the keypoint rode up and down the neck with the head (52 cm ahead at -40 degrees, 4 cm at +40)
  hip_height: [1.30, 1.14, 1.45]
  withers_ratio: [0.97, 0.95, 1.00]     # withers height / hip height
  body_length: [1.45, 1.30, 1.60]       # point of shoulder to pin bone
  chest_depth: [0.66, 0.62, 0.75]
  rib_width: [0.65, 0.55, 0.75]
  hip_width: [0.48, 0.42, 0.58]
  shoulder_width: [0.45, 0.38, 0.53]
  forearm_diameter: [0.14, 0.11, 0.17]
  cannon_diameter: [0.07, 0.06, 0.08]
  neck_length: [0.45, 0.35, 0.55]
  neck_diameter: [0.40, 0.32, 0.50]
  head_length: [0.48, 0.42, 0.53]
  head_width: [0.22, 0.18, 0.25]
  belly_sag: [0.04, 0.00, 0.08]         # belly below the chest floor
  hump_probability: 0.2                 # Brahman-cross hump over the withers
  hump_height: [0.05, 0.10]             # uniform when present
  tail_probability: 0.95

posture:                # uniform in +-value unless said otherwise
  leg_swing: 17.5       # each leg fore/aft from vertical
  leg_spread: 0.05      # lateral foot displacement
  neck_pitch: 40.0      # -40..+40: raised and lowered heads (v3 +-30; v4 until 2026-12-21 -30..+40)
  neck_pitch_center: 0.0
  neck_yaw: 10.0
  yaw: 15.0             # whole animal; reduced until the trunk fits the race
  lateral_offset: 0.05  # from the race centre line (also limited by the race)
  forward_offset: 0.08  # along the race
  gait_coupling: 0.0    # 0: each leg's swing drawn on its own; 1: the four swings of one walk (lateral sequence)

rig:
  race_center_x: 0.85   # the real scans' frame: race centre line at x 0.85
  race_width: 0.84      # wider than a standard 0.675..0.70 race: real scans span 0.79 m in x
  floor_z: -1.20        # rig frame: origin near the top of an average back
  animal_y: 0.425       # y of the middle of the animal's trunk (before forward_offset)
  center_y: 0.45        # middle of the camera rows along the race
  camera_spacing: 0.37  # along the race, within a row (real rig: 0.35..0.45)
  side_x: 0.93          # camera distance from the race centre line (~0.6 m from the flank)
  lower_z: -0.33
  lower_pitch: 0.0      # degrees down: the lower rows look horizontally at the flank
  upper_z: 0.42
  upper_pitch: 25.0
  top_z: 0.95           # 0.7..1.0 m above the back (v3: 0.85; higher keeps tall animals' hips in its strip)
  top_y: 0.40           # strip of the back from the neck's base to the hips
  kickboard_height: 0.45         # solid lower wall, below the near cameras' view
  rail_z: 0.45                   # top rail centre
  box_margin: 0.015              # race box = inside the walls minus this margin
  floor_margin: 0.03
  box_y: [-0.50, 1.18]           # background crop along the race: the real clouds span y -0.50..1.18 (v3: -0.46..1.08)
  depth_clamp_margin: 0.15       # lower-row cameras keep depth up to the race's centre plane + this:
                                 # the far-side front legs' inner faces under the brisket (v3: 0)
  depth_clamp_margin_upper: 0.0  # the same for the upper rows

collection:             # one data collection (semkp/synthetic/collection.py): spreads of its draws
  scans_per_collection: 0        # 0: a cohort is one collection; k: scans i // k share one
  build_rotation: 1.0            # rig as rebuilt: camera pose vs the design, sd deg per axis
  build_translation: 0.01        #   and m per axis
  residual_rotation: 0.12        # calibration residual, sd deg per axis (registration p95 ~7 mm)
  residual_translation: 0.0016   #   and m per axis
  kick_probability: 0.03         # per camera: knocked after calibration
  kick_rotation: 1.0             #   by sd deg per axis
  kick_translation: 0.01         #   and m per axis
  kick_onset: 200                #   from a scan index drawn uniformly below this
  lower_z: 0.015                 # lower rows' height, sd m (how far down the legs they see)
  lower_z_follow: 1.0            #   set for the herd: follows this share of its mean leg-top height's shift
  box_y: 0.02                    # each end of the background crop, sd m
  scan_box_y: 0.06               # and again per scan, sd m (v3: 0)
  depth_clamp_margin: 0.0        # sd m
  noise_scale: 0.15              # depth noise multiplier, sd of its log
  hole_scale: 0.3                # hole patches multiplier, sd of its log
  flying_scale: 0.3              # flying-pixel rate multiplier, sd of its log
  missing_frame_max: 0.01        # missing-frame probability, uniform 0..this
  population_shift: 0.03         # every body-size mean times 1 + N(0, this)
  hump_shift: 0.05               # hump rate + N(0, this)
  tail_shift: 0.03               # tail rate + N(0, this)
  posture_scale: 0.15            # every posture range multiplier, sd of its log

sensor:
  width: 424            # depth image; 848 x 480 is the D435's best mode
  height: 240
  focal_848: 426.0      # focal length in px at 848 wide (scaled with width)
  noise_focal_px: 426.0 # f of the noise model: the real scans are taken at 848 x 480
  baseline: 0.05
  subpixel: 0.08
  min_range: 0.17
  max_range: 3.0
  grazing: [78.0, 89.0] # incidence angles (deg) over which pixels fade out to holes
  patch_fraction: 0.03  # image share lost to random dropout patches
  patch_cell: 12        # patch size scale, px at 424 wide
  pixel_dropout_side: 0.0
  pixel_dropout_top: 0.6 # the real top camera returns few valid pixels (docs/RIG.md shares)
  edge_jump: 0.04       # depth step that makes a pixel a depth edge
  flying_probability: 0.3
  flying_max_trail: 0.6
  missing_frame_probability: 0.0

filter:
  max_points: 60000     # random subset before filtering: keeps ROR/SOR fast and density fixed
  ror_radius: 0.02
  ror_min_neighbors: 4
  sor_k: 8
  sor_std_ratio: 2.0
  max_keypoint_gap: 0.02  # redraw an animal with a keypoint this far from its cloud (unseen)

preprocess:             # passed to semkp.preprocess.preprocess_folder
  max_snap_distance: 0.05
  t_coef: 1.0
  target_form: reference
  eps: 10.0
