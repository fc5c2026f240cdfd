# python -m semkp.robustness ckpt=A [ckpt=B ...] [label=a label=b ...] [faults=all|drop_keypoint,kick] [input=DIR] [out=DIR] [tta=K]
# python -m semkp.robustness calibrate ckpt=A [data=... | input=DIR]
#   evaluate (default): every fault of conf/fault/ on the test cohort, tables and plots
#   calibrate: the low-confidence threshold from the validation scans under the faults,
#              stored in the checkpoint's meta (predict and evaluate then use it)
# The models' keypoint schema and target come from the checkpoints; keypoints, target,
# split and aug below only resolve conf/data/*'s interpolations (nothing is augmented).
defaults:
  - keypoints: cattle
  - target: reference
  - data: synthetic
  - split: full
  - aug: none
  - fault: default          # the faults and their severities (semkp.robustness.faults)
  - cameras: rig17          # which camera ids form each row (the row fault)
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

mode: evaluate          # evaluate | calibrate (a leading `calibrate` argument sets it)
ckpt: null              # a checkpoint of semkp.train, or several (ckpt=A ckpt=B)
labels: null            # their names in tables and plots (label=a label=b on the command line); null: RUN/STEM
input: null             # a folder of npz (DIR/preprocessed_data/*.npz or DIR/*.npz); null: data's subset
subset: null            # null: test (evaluate), val (calibrate)
faults: all             # all, or some of drop_random, drop_keypoint, kick, row, recalibrated, strays, cut
out: null               # null: RUN/robustness for one checkpoint, logs/robustness/DATE_TIME for several
limit: null             # at most this many scans (null: all)
device: cpu             # cpu | cuda | cuda:N | auto
threads: null           # torch threads: null = every core; 1 for jobs run side by side
min_points: null        # as predict
mirror: true             # heats averaged with the mirrored scan's (semkp.models.mirror); false: the single pass
shape_refine: null       # m^2, the shape decoder's joint refinement (e.g. 0.001); null: each checkpoint's (docs/shape.md)
missing_cameras: null   # true / false: the shape decoder's missing-camera reading over the checkpoint's (docs/shape.md); null: the checkpoint's
heat_fit: null           # m, the shape decoder's heat fit radius (0: off); null: each checkpoint's (docs/shape.md)
method: auto         # auto: shape when the checkpoint carries a keypoint shape model (semkp.shape), else refined | refined | argmax (the paper) | shape
radius: 0.03            # m, neighbourhood of `refined`
pck_cm: [2, 5, 10]
seed: 0                 # the faults' draws, and the subsampling of larger scans (as predict)
low_confidence: null    # flag threshold (peak heat); null: each checkpoint's calibrated one, else 0.6
tta: 1                  # K > 1: also the K-view answer (semkp.inference.tta): its RMSE, AUROC of its heat and spread
tta_fraction: 0.9
tta_mirror: true
calibration:
  error_cm: 10          # a keypoint is bad beyond this error
  recall: 0.9           # share of the bad keypoints the calibrated threshold flags
progress: true

hydra:
  run:
    dir: .
  output_subdir: null
