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

# The paper trains every size for the same epochs, so 50 scans get a quarter of the
# optimiser steps of 200. On a short schedule (preset=cpu_sweep: 15 epochs, batch 4)
# that leaves the 50-scan models untrained (test RMSE 11-51 cm on generator v3), and
# Table II then measures training progress, not the value of data.
# sampling.equal_steps=true gives every size the steps of `epochs` over
# `reference_scans` scans: epochs x reference_scans / n_train (semkp.resolvers).
sampling:
  equal_steps: false        # false: the paper's rule (the same epochs at every size)
  reference_scans: 247      # the default data's full training split (274 scans less 27 for validation)

trainer:
  max_epochs: ${equal_step_epochs:${sampling.equal_steps},${sweep_epochs.short},${sampling.reference_scans},${split.n_train}}

hydra:
  sweeper:
    params:
      backbone: pointnet2,kpconv
      split: n200,n100,n50
      aug: all,none
