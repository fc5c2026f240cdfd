# @package _global_
# Shared by the paper's sweeps (ablation_aug, table_rmse, sampling_study); not a sweep
# by itself. The paper's setting by default (preset=paper: batch 1, every point, SGD,
# full-size backbones); `preset=cpu_sweep` is the reduced form for a 2-core CPU.
#
# Epochs: the paper's 50 (and 150 for Table I's long run), unless the preset defines
# `sweep_epochs` (cpu_sweep does). A preset is merged before the experiment, so the
# experiment reads the preset's numbers instead of overwriting them.
#
# Seeds: `seeds=N` (1, 2, 3, 5 or 10) runs every cell with seeds 1..N; `seed=7,8`
# on the command line replaces the list outright (command-line sweeps win over
# hydra.sweeper.params). The report gives mean and spread over the seeds of a cell.
defaults:
  - override /preset: paper

seed: 1
seeds: 1
seed_lists: {"1": "1", "2": "1,2", "3": "1,2,3", "5": "1,2,3,4,5", "10": "1,2,3,4,5,6,7,8,9,10"}

trainer:
  max_epochs: ${oc.select:sweep_epochs.short,50}

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      seed: ${oc.select:seed_lists.${seeds},seeds_must_be_1_2_3_5_or_10}
