# Only the shear_forward augmentation (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

shear_forward:
  enabled: true
