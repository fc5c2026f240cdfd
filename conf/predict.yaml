# python -m semkp.inference.predict [ckpt=PATH|pretrained] input=PATH [out=DIR] [device=cuda] [method=auto]
# Needs only the checkpoint: backbone, keypoint schema and n_points come from its meta.
defaults:
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

ckpt: null              # a checkpoint written by semkp.train (e.g. RUN/checkpoints/last.ckpt);
                        # null or `pretrained`: the model bundled with semkp (semkp/pretrained/)
input: null             # one scan (.ply / .npz) or a folder of them (or an original-layout ROOT)
out: null               # null: INPUT_FOLDER/predictions
device: cpu             # cpu | cuda | cuda:N | auto
threads: null           # torch threads: null = every core; 1 for jobs run side by side
method: auto         # auto: shape when the checkpoint carries a keypoint shape model (semkp.shape), else refined | refined | argmax (the paper) | shape
radius: 0.03            # m, neighbourhood of `refined`
shape_refine: null      # m^2, the shape decoder's joint refinement (e.g. 0.001); null: the checkpoint's (docs/shape.md)
missing_cameras: null   # true / false: the shape decoder's missing-camera reading over the checkpoint's (docs/shape.md); null: the checkpoint's
heat_fit: null          # m, the shape decoder's heat fit radius (0: off); null: the checkpoint's (docs/shape.md)
low_confidence: null    # flag keypoints whose peak heat is below; null: the checkpoint's calibrated
                        # threshold (semkp.robustness calibrate), else 0.6 (paper: 0.79 seen, 0.45 poorly seen)
seed: 0                 # subsampling of scans larger than the model's n_points (as preprocess)
min_points: null        # refuse smaller scans; null: PointNet++'s first sampling level, else n_points/10
png: true               # also write the three-view render
full_cloud: true        # a subsampled scan's heat spread back to every input point (nearest seen point)
mirror: true            # each pass's heat averaged with the mirrored scan's (semkp.models.mirror); false: the single pass
tta: 1                  # views per scan: 1 the single pass; K > 1 averages the heat of K views (semkp.inference.tta)
tta_fraction: 0.9       # share of the points each extra view keeps
tta_mirror: true        # every second extra view mirrored in x (channels relabelled by the flip permutation)
progress: true

hydra:
  run:
    dir: .
  output_subdir: null
