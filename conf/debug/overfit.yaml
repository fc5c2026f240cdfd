# @package _global_
# Overfit one batch without augmentation: the loss must go to ~0, the RMSE to ~0.
defaults:
  - override /aug: none
task_name: debug
trainer:
  overfit_batches: 1
  max_epochs: 200
  check_val_every_n_epoch: 20
