# python -m semkp.train [backbone=pointnet2|kpconv] [aug=all|none|scale|...] [trainer=cpu|gpu|ddp]
# One defaults list names every group once; a run is this list plus overrides.
defaults:
  - _self_
  - keypoints: cattle
  - target: reference
  - data: synthetic
  - split: full
  - aug: all
  - backbone: pointnet2
  - optim: adam             # AdamW + cosine (make train); preset=paper: the paper's SGD
  - model: default
  - callbacks: default
  - logger: tensorboard
  - trainer: cpu
  - preset: cpu             # cpu (make train) | paper (GPU): sizes, optimiser, epochs
  - preset_backbone: ${preset}_${backbone}   # one file per preset x backbone: a missing one fails here
  - paths: default
  - hydra: default
  - experiment: null
  - debug: null

task_name: train
sweep_epochs:         # epochs of the paper's sweeps (conf/experiment/): its 50 and 150;
  short: 50           # preset=cpu_sweep shortens them (15, 45); semkp.report reads them
  long: 150
tags: [dev]
seed: 42
train: true
test: true            # evaluate the test cohort with the best checkpoint after fit
torch_threads: auto  # auto: the cores left beside the DataLoader workers (at least 1)
ckpt_path: null       # resume: a checkpoint path, or "last" for this run dir's last.ckpt
init_from: null       # start from these network weights (a checkpoint, or `pretrained`: the bundled
                      # model); fresh optimiser, schedule and epochs; other keypoints: a new output layer
freeze: null          # with init_from: parts kept fixed, e.g. encoder, or [encoder,decoder] (semkp.finetune)
resume: null          # RUN_DIR: rerun that run's saved config.yaml from its last.ckpt, in RUN_DIR
