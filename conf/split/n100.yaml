# The paper's sampling study: 100 training scans (a seeded subset; see full.yaml).
defaults:
  - full
  - _self_

n_train: 100
