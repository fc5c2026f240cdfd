# python -m semkp.shape ckpt=PATH|pretrained [annotations=DIR] [data=...] [bundle=true]
# Fit a checkpoint's keypoint shape decoder (semkp.shape) as training does at its end:
# the shape model on the training split's annotations (or on annotations=DIR, a folder
# of annotation CSVs: a user's real ones), its weight chosen on data's validation split
# with the checkpoint's own network; then written into the checkpoint's meta.
defaults:
  - keypoints: cattle
  - target: reference
  - data: synthetic
  - split: full
  - aug: none
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

ckpt: null          # a checkpoint of semkp.train (rewritten in place), or `pretrained`
annotations: null   # a folder of annotation CSVs (or ROOT with annotations/); null: data's training split
weight: null        # the shape weight of the decoder (of d2 / 2 against -log heat); null: semkp.shape.fit.WEIGHTS (0.1)
floor: null         # the shape model's isotropic floor (mean shape's unit, ~1.6 m); null: the network's own validation error
mirror: true        # fit on mirror-averaged validation heats, as inference decodes them (semkp.models.mirror)
build_sigma: 0.1    # the shape model's covariance widened by a per-axis scale of this sd (aug=all's scale.sigma); 0: the herd's own
refine: true        # also choose the joint refinement's variance (shape_refine, m^2) on validation; false: none (docs/shape.md)
refine_after_fit: true   # with refine: choose that variance again after the heat fit, the lost keypoint's weight scaled (the default since the thirty-eighth; docs/shape.md)
refine_hit_first: true   # with refine_after_fit: a keypoint the missing-camera reading reads as hit keeps the first variance too (its weight scaled; false: the thirty-fifth's, not adopted; docs/shape.md)
fit: true           # also choose the heat fit's radius (heat_fit, m) on validation, with the refinement's variance; false: none (docs/shape.md)
fit_peak: local     # the heat fit reads heats against the hottest point near the keypoint (local), with the peak height free (free), free only where a keypoint lost its support (hole), or both blended, the free share chosen on validation (blend; docs/shape.md)
cameras: true       # also store the rig's camera table from the validation scans, for the missing-camera reading (docs/shape.md); false: none
bundle: false       # ckpt=pretrained only: rewrite the bundled file semkp/pretrained/model.pt
device: cpu
threads: null           # torch threads: null = every core; 1 for jobs run side by side

hydra:
  run:
    dir: .
  output_subdir: null
