# @package _global_
# The paper's setting (GPU machines): every point, batch 1, SGD lr 0.01 momentum 0.9,
# full-size backbones (conf/preset_backbone/paper_<backbone>.yaml); pick the epochs with
# trainer.max_epochs (50 or 150).
defaults:
  - override /optim: sgd
  - override /aug: all   # the paper's, for every backbone (KPConv's recipe: all_occlusion)
data:
  batch_size: 1
  train_points: 20000
  test_curve: -1      # the paper's figure: test loss per epoch, every test scan
trainer:
  max_epochs: 50
