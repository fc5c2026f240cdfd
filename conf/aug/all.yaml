# Every augmentation of the paper (shape and parameters: none.yaml).
defaults:
  - none
  - _self_

calibration: {enabled: true}
dropout: {enabled: true}
scale: {enabled: true}
flip: {enabled: true}
shear_sideway: {enabled: true}
shear_forward: {enabled: true}
