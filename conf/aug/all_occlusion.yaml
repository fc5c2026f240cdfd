# Every augmentation of the paper, plus the keypoint-targeted occlusion (a keypoint's main
# cameras dropped in half of the samples; conf/aug/none.yaml, semkp/augment/occlusion.py).
defaults:
  - all
  - _self_

occlusion: {enabled: true}
