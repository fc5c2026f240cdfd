# The target domain of experiment=finetune_study: a rig and a herd the bundled model
# (trained on `default`) never saw. Another build of the rig (another seed: other camera
# poses, calibration residual, kicks and sensor conditions; the lower rows mounted 6 cm
# lower and the side cameras 5 cm farther out; a rougher build), and another population
# (bigger-framed animals, half of them Brahman-cross with a hump, wider spreads between
# collections). 50 annotated training scans (the study draws 5, 10, 25, 50 of them) and
# 100 test scans, each cohort its own data collection as in the default.
#   python -m semkp.synthesize synthetic=finetune_target out=DIR    # look at it
defaults:
  - default
  - _self_

seed: 14
cohorts:
  train: 50
  test: 100

animal:
  hip_height: [1.36, 1.20, 1.50]
  body_length: [1.52, 1.36, 1.66]
  hump_probability: 0.5

rig:
  lower_z: -0.39        # default -0.33: the lower rows see further down the legs
  side_x: 0.98          # default 0.93

collection:
  build_rotation: 2.0
  build_translation: 0.02
  population_shift: 0.06
  hump_shift: 0.1
