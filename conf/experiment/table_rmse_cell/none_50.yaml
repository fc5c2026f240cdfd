# @package _global_
# Table I, first column: no augmentation, 50 epochs (cpu_sweep: sweep_epochs.short).
defaults:
  - override /aug: none

trainer:
  max_epochs: ${sweep_epochs.short}
