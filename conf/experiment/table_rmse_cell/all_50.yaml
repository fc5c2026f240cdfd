# @package _global_
# Table I, second column: every augmentation, 50 epochs (cpu_sweep: sweep_epochs.short).
defaults:
  - override /aug: all

trainer:
  max_epochs: ${sweep_epochs.short}
