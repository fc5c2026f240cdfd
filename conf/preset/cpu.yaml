# @package _global_
# The CPU default (`make train`): sized for a 2-core machine without a GPU, ~15 min of
# training on the 274 + 136-scan synthetic default (README "Measured").
# The backbone's sizes come from conf/preset_backbone/cpu_<backbone>.yaml.
defaults:
  - override /optim: adam   # the paper's SGD (batch 1) learns too slowly at batch 4: README
data:
  batch_size: 4
  train_points: 8192        # drawn per training scan after augmentation; val/test: every point
trainer:
  max_epochs: 40
