# @package _global_
# Issue 13: which augmentation buys robustness to which fault of the rig, and whether the
# heat flags it. backbone x aug {none, dropout, calibration, all}; 8 jobs per seed. Each
# job trains, tests, then (its after_training step, semkp.robustness.after_training)
# calibrates the best checkpoint's low-confidence threshold on the validation scans under
# the faults (stored in its meta) and runs every fault of conf/fault/default.yaml on the
# test cohort into RUN/robustness/.
#   python -m semkp.train experiment=robustness preset=cpu_sweep     # reduced, 2-core CPU
#   python -m semkp.report logs/robustness/multiruns/DATE_TIME        # tables
# Cost beyond training (an estimate from predict's 0.10 / 0.15 s per 20000-point scan on
# the 2-core CPU, PointNet++ / KPConv; not measured for this sweep): each scan runs clean
# and as 31 faulted inputs, so 136 test scans take ~7 / ~11 min and 27 validation scans
# ~1.5 / ~2 min per job. robustness.limit=N caps the scans of each set.
defaults:
  - sweep_base
  - /fault@robustness.fault: default
  - /cameras@robustness.cameras: rig17
  - _self_

task_name: robustness
tags: [robustness]

# semkp.train calls every step named here after testing, as step(cfg, trainer, datamodule)
after_training:
  robustness:
    _target_: semkp.robustness.after_training

robustness:
  calibrate: true       # the threshold from validation scans under faults, into the checkpoint
  evaluate: true        # every fault on the test cohort, RUN/robustness/
  faults: all
  limit: null           # at most this many scans of each set
  device: auto          # where the faulted scans run: auto = cuda if available
  method: refined
  radius: 0.03
  pck_cm: [2, 5, 10]
  seed: 0
  low_confidence: null  # the calibrated threshold
  tta: 1                # K > 1: also measure K-view test-time augmentation
  tta_fraction: 0.9
  tta_mirror: true
  calibration:
    error_cm: 10
    recall: 0.9

hydra:
  sweeper:
    params:
      backbone: pointnet2,kpconv
      aug: none,dropout,calibration,all
