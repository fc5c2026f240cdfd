# @package _global_
# The paper's Table II, test MSE of the heat targets (x 10^-3) against the training-set
# size, with and without augmentation: backbone x split {n200, n100, n50} x aug {all,
# none}, 50 epochs; 12 jobs per seed (6 on one backbone: backbone=pointnet2).
# The subsets are nested and the validation scans fixed (conf/split/full.yaml).
#   python -m semkp.train experiment=sampling_study [preset=cpu_sweep] [trainer=gpu]
#   python -m semkp.report logs/sampling_study/multiruns/DATE_TIME
defaults:
  - sweep_base
  - _self_

task_name: sampling_study
tags: [sampling_study]

hydra:
  sweeper:
    params:
      backbone: pointnet2,kpconv
      split: n200,n100,n50
      aug: all,none
