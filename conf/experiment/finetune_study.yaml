# @package _global_
# Issue 14: how many annotated target scans does pre-training save? On a target domain
# the bundled model (semkp/pretrained/, `make pretrained`) never saw (the generator preset
# conf/synthetic/finetune_target.yaml: another rig build, a shifted population; 50
# training and 100 test scans), N = 5, 10, 25, 50 target training scans, each trained
# from scratch and from the bundled model (init_from=pretrained), tested on the 100
# target test scans; plus the zero-shot point: the bundled model tested with no
# fine-tuning (a job with train=false: the same test code as every other cell).
#   python -m semkp.train experiment=finetune_study                  # 9 jobs, seed 1
#   python -m semkp.train experiment=finetune_study seeds=3          # 27 jobs
#   python -m semkp.report logs/finetune_study/multiruns/DATE_TIME
#
# Same optimiser steps for every N: trainer.max_steps = finetune_steps with the cosine
# schedule counted in steps (model.scheduler_interval=step, T_max = the steps), epochs
# unbounded (max_epochs -1), so 5 scans are seen ~800 times and 50 scans ~80 times, each
# for the same 1000 steps of 4 scans (the last batch of an epoch may hold fewer). Both
# arms use the same AdamW and learning rate (the preset's).
# No validation scans (split.val_fraction 0): the N annotations are all the user has, so
# the weights after the last step are tested (none is picked on held-out target scans).
# The network is preset=cpu's PointNet++ (the bundled model's: `make pretrained` trains
# with `make train`'s settings); init_from refuses any other.
# Cost (an estimate from the cpu_sweep timings of conf/preset/cpu_sweep.yaml: 0.24 s per
# step, ~15 s to start, ~0.15 s per test scan; not measured for this sweep): ~4.5 min per
# training job, ~8 jobs -> ~40 min, plus ~4 min to generate the 150 target scans once.
defaults:
  - override /preset: cpu
  - override /synthetic@data.source.generator: finetune_target
  - _self_

task_name: finetune_study
tags: [finetune_study]

finetune_steps: 1000      # optimiser steps of every training job
finetune_cell: finetune_5 # the job's cell (swept below)
finetune_cells:           # cell -> arm, N target training scans (null: all), init_from, train
  zero_shot:   {arm: zero_shot, n: null, init: pretrained, train: false}
  scratch_5:   {arm: scratch,  n: 5,  init: null, train: true}
  scratch_10:  {arm: scratch,  n: 10, init: null, train: true}
  scratch_25:  {arm: scratch,  n: 25, init: null, train: true}
  scratch_50:  {arm: scratch,  n: 50, init: null, train: true}
  finetune_5:  {arm: finetune, n: 5,  init: pretrained, train: true}
  finetune_10: {arm: finetune, n: 10, init: pretrained, train: true}
  finetune_25: {arm: finetune, n: 25, init: pretrained, train: true}
  finetune_50: {arm: finetune, n: 50, init: pretrained, train: true}

init_from: ${finetune_cells.${finetune_cell}.init}
train: ${finetune_cells.${finetune_cell}.train}
split:
  n_train: ${finetune_cells.${finetune_cell}.n}   # nested subsets of one permutation (data.split_cohort)
  val_fraction: 0

trainer:
  max_steps: ${finetune_steps}
  max_epochs: -1
model:
  scheduler_interval: step
  image_every_n_epochs: 0
  log_cloud: false
optim:
  scheduler:
    T_max: ${trainer.max_steps}

# seeds=N runs every cell with seeds 1..N (as conf/experiment/sweep_base.yaml, which this
# study does not use: it sets the paper's preset, whose network is not the bundled one's)
seed: 1
seeds: 1

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      finetune_cell: zero_shot,scratch_5,scratch_10,scratch_25,scratch_50,finetune_5,finetune_10,finetune_25,finetune_50
      seed: ${seed_list:${seeds}}
