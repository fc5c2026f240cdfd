# @package _global_
# Table I, third column: every augmentation, 150 epochs (cpu_sweep: sweep_epochs.long).
defaults:
  - override /aug: all

trainer:
  max_epochs: ${sweep_epochs.long}
