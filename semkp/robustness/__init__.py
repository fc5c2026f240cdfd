"""Robustness: what the rig's faults do to trained models, and whether their heat flags it.

- `faults`: the faults (`FAULTS`, `Fault`, `fault_list`, `apply_fault`) and their exact
  definitions; `camera_faults`: the camera edits (drop, move, the affected rule); the
  edits below the legs are semkp.augment.below_legs (training's cloud-end augmentation
  shares them);
- `run`: `Options` and running the faults over a cohort (`run_faults`, `Record`);
- `metrics`: the summary rows (`summarize`, `goal_lines`);
- `outputs`: tables, figures and the written folder (`evaluate_checkpoints`);
- `calibration`: the low-confidence threshold from validation scans under the faults;
- `command`: `python -m semkp.robustness` (`main`, `cli_arguments`) and `after_training`,
  the step `experiment=robustness` names after training (conf/experiment/robustness.yaml).

Built on semkp.inference (the Predictor, test-time augmentation, uncertainty) and
semkp.augment; nothing below imports this package.
"""
from semkp.robustness.faults import (FAULTS, Fault, Faulted, FaultSettings, apply_fault,
                                     fault_list, fault_rng, settings_from_config)
from semkp.robustness.run import CLEAN, DEFAULT_PCK_CM, Options, Record, run_faults, score_input
from semkp.robustness.metrics import goal_lines, summarize
from semkp.robustness.outputs import (checkpoint_label, evaluate_checkpoints, fault_figure,
                                      instances_csv, render, table)
from semkp.robustness.calibration import calibrate_predictor, calibration_line, store_calibration
from semkp.robustness.command import after_training, cli_arguments, main

__all__ = ["FAULTS", "Fault", "Faulted", "FaultSettings", "apply_fault", "fault_list",
           "fault_rng", "settings_from_config", "CLEAN", "DEFAULT_PCK_CM", "Options", "Record",
           "run_faults", "score_input", "goal_lines", "summarize", "checkpoint_label",
           "evaluate_checkpoints", "fault_figure", "instances_csv", "render", "table",
           "calibrate_predictor", "calibration_line", "store_calibration", "after_training",
           "cli_arguments", "main"]
