# python -m semkp.annotate root=ROOT [ckpt=PATH|pretrained] [port=8765] [preprocess=true]
# A local web app to annotate and review the keypoints of ROOT/clouds/*.ply (docs/annotate.md).
# With a model the page's list is a review queue: least confident first (sort=doubt), or,
# when the checkpoint carries a keypoint shape model, least plausible shape first
# (sort=plausibility: the keypoints' d2 under it, highest first). The page opens the
# first scan of the queue; its URL names the open scan (#scan=NAME), so a reload or a
# copied link (http://127.0.0.1:8765/#scan=NAME) opens that scan again.
defaults:
  - keypoints: cattle
  - target: reference      # the target preprocess=true writes (as conf/preprocess.yaml)
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

root: null               # the folder with clouds/ (and annotations/, written here)
ckpt: null               # a checkpoint of semkp.train, or `pretrained`: first drafts
predictions: null        # without ckpt: semkp.inference.predict's NAME.json; null: ROOT/predictions/
host: 127.0.0.1          # 0.0.0.0 opens it to the network (no login: only on a network you trust)
port: 8765               # 0: any free port
device: cpu              # the model's: cpu | cuda | cuda:N | auto
mirror: true             # heats averaged with the mirrored scan's (semkp.models.mirror); false: the single pass
method: auto             # auto: shape when the checkpoint carries a keypoint shape model
                         # (semkp.shape), else refined | refined | argmax (the paper) | shape;
                         # any method gives each scan its shape d2 when the checkpoint has one
radius: 0.03             # m, neighbourhood of `refined` (and of `shape`'s refinement)
low_confidence: null     # flag peak heat below; null: the checkpoint's calibrated value, else 0.6
seed: 0                  # subsampling of scans larger than the model's input; preprocess's seed
verbose: false           # log every request to stderr

# preprocess=true: each save also (re)writes ROOT/preprocessed_data/NAME.npz in the
# background, with these settings (the same as conf/preprocess.yaml's)
preprocess: false
n_points: 20000
max_snap_distance: 0.05
t_coef: 1.0

hydra:
  run:
    dir: .
  output_subdir: null
