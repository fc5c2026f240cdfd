# Tiny synthetic data set for tests and CI: 8 + 4 scans of 2048 points.
defaults:
  - default
  - _self_

n_points: 2048
cohorts:
  train: 8
  test: 4
