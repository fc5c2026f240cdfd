# Only the flip augmentation (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

flip:
  enabled: true
