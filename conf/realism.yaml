# python -m semkp.realism input=DIR [reference=DIR] [out=DIR]
# Coverage, camera shares, spacing, bounding box and keypoint geometry of the scans of
# a folder in the original layout (DIR/clouds/*.ply + DIR/annotations/*.csv), side by
# side with a reference folder (e.g. your real scans against a synthetic preset).
defaults:
  - keypoints: cattle
  - cameras: rig17
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

input: null         # the folder to measure (a cohort folder: DIR/clouds, DIR/annotations)
reference: null     # optional second folder, shown beside it
label: null         # column names (default: the folder names)
reference_label: null
out: null           # null: INPUT/realism/ (realism.md, realism.json, realism.png)
limit: null         # at most this many scans per folder (sorted by name)

hydra:
  run:
    dir: .
  output_subdir: null
