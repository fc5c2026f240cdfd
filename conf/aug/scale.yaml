# Only the scale augmentation (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

scale:
  enabled: true
