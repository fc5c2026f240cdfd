# Only the dropout augmentation (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

dropout:
  enabled: true
