# The randomised preset on the v4 default of 2026-12-21 (v4_neck40: the neck pivoting about
# its root, its keypoint riding along it): the transfer benchmark's `randomized`
# collection for the v4 base (`python -m semkp.transfer preset=v4
# randomized=randomized_v4_neck40`), the same scans as before generator v5.
defaults:
  - randomized
  - _self_

version: 4
animal:
  neck_base_arc: 0.0
