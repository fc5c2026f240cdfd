# Only the calibration augmentation (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

calibration:
  enabled: true
