# @package _global_
# The paper's sweeps (conf/experiment/) reduced for a 2-core CPU: `preset=cpu` (AdamW
# with a cosine schedule, batch 4, 8192 points drawn per training scan, the smaller
# backbones of conf/preset_backbone/cpu_sweep_<backbone>.yaml) with 15 epochs where the
# paper has 50 and 45 where it has 150 (the paper's 1 : 3). Validation and test still
# use every point.
#
# Why 15 (30 until 2026-12-18): every sweep of one backbone must finish in 90 min here
# with 3 seeds on the cells that carry the paper's claims. The largest is table_rmse's
# two long columns x 3 seeds = 6 jobs of 3x the short schedule, i.e. 18 short jobs; a
# 30-epoch job took ~10 min on the 2-core machine, so 18 of them were ~3 h. At 15 epochs
# a short job takes ~6-7 min (PointNet++) and ~5-7 min (KPConv at a 3 cm first grid;
# ~3.3 min at the 4 cm grid conf/preset_backbone/cpu_sweep_kpconv.yaml now uses).
# What it costs in accuracy: experiments/RESULTS.md ("The shorter cpu_sweep").
defaults:
  - cpu
  - override /aug: all   # the paper's sweeps: its augmentations for every backbone (KPConv's recipe: all_occlusion)
  - _self_

sweep_epochs:
  short: 15      # the paper's 50
  long: 45       # the paper's 150 (Table I's last two columns)
trainer:
  max_epochs: ${sweep_epochs.short}
model:
  log_cloud: false   # 3-D clouds in TensorBoard: tens of MB over a sweep, not needed for tables
