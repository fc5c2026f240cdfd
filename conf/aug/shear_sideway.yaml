# Only the shear_sideway augmentation (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

shear_sideway:
  enabled: true
