# @package _global_
# The paper's Table I, keypoint RMSE (cm) on the test cohort: backbone x {no
# augmentation 50 epochs, all augmentations 50 epochs, all augmentations 150 epochs},
# and a fourth column the paper lacks, no augmentation 150 epochs (the control that
# tells epochs from augmentation); 8 jobs per seed. The three columns are not a product (aug x epochs), so each is a
# config of the group experiment/table_rmse_cell, swept as one key.
#   python -m semkp.train experiment=table_rmse [preset=cpu_sweep] [trainer=gpu]
#   python -m semkp.report logs/table_rmse/multiruns/DATE_TIME
defaults:
  - sweep_base
  - _self_
  - /experiment/table_rmse_cell: all_50

task_name: table_rmse
tags: [table_rmse]

hydra:
  sweeper:
    params:
      backbone: pointnet2,kpconv
      experiment/table_rmse_cell: none_50,all_50,all_150,none_150
