# @package _global_
# The paper's augmentation ablation (Falque et al. 2023, Fig. 6: train and test loss per
# epoch for each augmentation): backbone x aug, 50 epochs; 16 jobs per seed.
#   python -m semkp.train experiment=ablation_aug                        # the paper's setting (add trainer=gpu)
#   python -m semkp.train experiment=ablation_aug preset=cpu_sweep       # reduced, 2-core CPU
#   python -m semkp.report logs/ablation_aug/multiruns/DATE_TIME          # tables + figure
# See experiments/README.md (one backbone: backbone=pointnet2 on the command line).
defaults:
  - sweep_base
  - _self_

task_name: ablation_aug
tags: [ablation_aug]

hydra:
  sweeper:
    params:
      backbone: pointnet2,kpconv
      aug: none,calibration,dropout,scale,flip,shear_forward,shear_sideway,all
