# python -m semkp.preprocess root=DIR [n_points=20000] [n_jobs=2] [overwrite=true]
defaults:
  - keypoints: cattle
  - target: reference
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

root: null               # the folder with clouds/ and annotations/
n_points: 20000          # points kept per scan (seeded random subset; padded if fewer)
seed: 0
max_snap_distance: 0.05  # m; an annotated keypoint farther than this from every point is an error
t_coef: 1.0              # heat-method time step coefficient (potpourri3d)
n_jobs: 1                # scans in parallel (joblib)
overwrite: false         # redo scans whose npz is up to date
progress: true

hydra:
  run:
    dir: .
  output_subdir: null
