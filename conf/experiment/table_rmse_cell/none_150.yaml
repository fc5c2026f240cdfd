# @package _global_
# Table I, fourth column (not in the paper): no augmentation, 150 epochs (cpu_sweep:
# sweep_epochs.long). The control that tells what the long schedule buys from what
# augmentation buys: all_150 against none_150 at equal epochs.
defaults:
  - override /aug: none

trainer:
  max_epochs: ${sweep_epochs.long}
