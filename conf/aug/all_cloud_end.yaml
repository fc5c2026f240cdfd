# Every augmentation of the paper, plus the cloud-end parts (strays and a cut below the
# leg tops; conf/aug/none.yaml): for models meant for real scans, whose clouds end just
# below the leg tops with a few strays further down.
defaults:
  - all
  - _self_

strays: {enabled: true}
cut: {enabled: true}
