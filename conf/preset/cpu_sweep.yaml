# @package _global_
# The paper's sweeps (conf/experiment/) reduced for a 2-core CPU: `preset=cpu` (AdamW
# with a cosine schedule, batch 4, 8192 points drawn per training scan, the smaller
# backbones of conf/preset_backbone/cpu_sweep_<backbone>.yaml) with 30 epochs where the
# paper has 50 and 90 where it has 150. Validation and test still use every point.
#
# Why 30: sampling_study on one backbone (6 jobs) must finish in an hour here. Measured
# (PointNet++, quiet machine): 0.24 s per training step of 4 scans, 1.3 s to validate
# 27 scans, ~15 s per job to start and test 136 scans; so 6 jobs x 30 epochs of
# 200/100/50 scans take ~27 min, ~40 min with another job sharing the cores. 40 epochs
# (`preset=cpu`, 6.5 cm on the full cohort) would be ~35 / ~52 min. The same numbers put
# ablation_aug at ~65 min and table_rmse at ~40 min per backbone (KPConv: see
# experiments/README.md).
defaults:
  - cpu
  - _self_

sweep_epochs:
  short: 30      # the paper's 50
  long: 90       # the paper's 150 (Table I's last column)
trainer:
  max_epochs: ${sweep_epochs.short}
model:
  log_cloud: false   # 3-D clouds in TensorBoard: tens of MB over a sweep, not needed for tables
