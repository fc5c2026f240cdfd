# @package _global_
# Shared by the paper's sweeps (ablation_aug, table_rmse, sampling_study); not a sweep
# by itself. The paper's setting by default (preset=paper: batch 1, every point, SGD,
# full-size backbones); `preset=cpu_sweep` is the reduced form for a 2-core CPU.
#
# Epochs: `sweep_epochs` of conf/train.yaml (the paper's 50, and 150 for Table I's long
# run); preset=cpu_sweep sets 15 and 45. A preset is merged before the experiment, so
# the experiment reads the preset's numbers instead of overwriting them.
#
# Seeds: `seeds=N` (any positive integer) runs every cell with seeds 1..N (the resolver
# semkp.resolvers.seed_list; anything else stops the multirun before its first job);
# `seed=7,8` on the command line replaces the list outright (command-line sweeps win
# over hydra.sweeper.params). The report gives mean and spread over the seeds of a cell.
defaults:
  - override /preset: paper

seed: 1
seeds: 1

trainer:
  max_epochs: ${sweep_epochs.short}

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: ${seed_list:${seeds}}
