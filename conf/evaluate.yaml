# python -m semkp.inference.evaluate ckpt=PATH [data=synthetic|folder data.source.root=ROOT] [subset=test]
#                         [input=DIR (a folder of npz instead of data)] [method=auto]
# The model, its keypoint schema and its target come from the checkpoint; keypoints,
# target, split and aug below only resolve conf/data/*'s interpolations (aug is unused:
# evaluation never augments).
defaults:
  - keypoints: cattle
  - target: reference
  - data: synthetic
  - split: full
  - aug: none
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

ckpt: null              # a checkpoint written by semkp.train, or `pretrained` (the bundled model)
input: null             # a folder of npz (DIR/preprocessed_data/*.npz or DIR/*.npz); null: data's subset
subset: test            # test | val | train (of the DataModule; never augmented)
out: null               # null: RUN/evaluation next to RUN/checkpoints/
device: cpu             # cpu | cuda | cuda:N | auto
threads: null           # torch threads: null = every core; 1 for jobs run side by side
method: auto         # auto: shape when the checkpoint carries a keypoint shape model (semkp.shape), else refined | refined | argmax (the paper) | shape
radius: 0.03            # m, neighbourhood of `refined`
shape_refine: null      # m^2, the shape decoder's joint refinement (e.g. 0.001); null: the checkpoint's (docs/shape.md)
missing_cameras: null   # true / false: the shape decoder's missing-camera reading over the checkpoint's (docs/shape.md); null: the checkpoint's
heat_fit: null          # m, the shape decoder's heat fit radius (0: off); null: the checkpoint's (docs/shape.md)
pck_cm: [2, 5, 10]
n_render: 2             # renders of the best and of the worst scans
seed: 0                 # subsampling of scans larger than the model's n_points (as predict)
min_points: null        # as predict
mirror: true             # heats averaged with the mirrored scan's (semkp.models.mirror); false: the single pass
low_confidence: null    # flag threshold (peak heat); null: the checkpoint's calibrated one, else 0.6
progress: true

hydra:
  run:
    dir: .
  output_subdir: null
