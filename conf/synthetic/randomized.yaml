# Domain randomisation: training scans from many data collections (10 scans each),
# drawn widely: rig builds, how far down the legs the lower rows see, how much of the
# head and rump the background crop keeps, how far past the race centre the side
# cameras' depth threshold reaches (far-side glimpses and strays), sensor noise, holes,
# flying pixels and missing frames, populations and postures. For models meant to work
# on a rig nobody simulated. `python -m semkp.train synthetic@data.source.generator=randomized`
defaults:
  - default
  - _self_

cohorts:
  train: 274
  test: 68

collection:
  scans_per_collection: 10
  build_rotation: 2.0
  build_translation: 0.03
  kick_probability: 0.05
  lower_z: 0.05                   # lower rows' height: from seeing 15 cm of leg to none
  box_y: 0.08                     # the crop's ends: more or less of the head and rump
  depth_clamp_margin: 0.06
  noise_scale: 0.4
  hole_scale: 0.6
  flying_scale: 0.6
  missing_frame_max: 0.05
  population_shift: 0.06
  hump_shift: 0.2
  tail_shift: 0.1
  posture_scale: 0.3
