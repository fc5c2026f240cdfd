# Test-time faults of the rig and their severities (semkp.robustness.faults; exact definitions in
# its docstring). Used by `python -m semkp.robustness` and by training with a
# robustness config (experiment=robustness). Every draw is seeded by (seed, fault,
# scan name): the severities of a fault share it (the same camera kicked harder).
drop_random:
  cameras: [1, 2, 4]          # k cameras of the scan dropped, drawn at random
drop_keypoint:
  cameras: [1, 2]             # per keypoint, the k cameras holding most points within affected.radius of it
kick:
  severities: [[0.5, 0.5], [1, 1], [2, 2], [4, 4]]   # [degrees, cm]: one camera rotated about its points' centroid and shifted
row:
  rows: [right_lower, right_upper, left_lower, left_upper]   # a whole row of one side missing (conf/cameras/)
recalibrated:
  scales: [1.0]               # multiples of the sigmas below
  rotation_sigma: 0.0042      # rad per rotation-vector component; with translation_sigma: p95 ~7 mm between cameras
  translation_sigma: 0.00125  # m per axis (derivation: semkp.robustness.faults.RECALIBRATION_SIGMAS)
  residual: null              # a measured per-camera residual (JSON, semkp.robustness.faults.read_residual) instead of the sigmas
strays:
  fractions: [0.002, 0.004, 0.01]   # points added below and beside the body, share of the scan's points
cut:
  depths: [0.0, 0.025, 0.05, 0.10]  # m below the mean leg-top height; every lower point removed (not the keypoints)
affected:
  radius: 0.10                # m: a camera fault affects the keypoints for which the faulted cameras
  share: 0.25                 # held at least this share of the points within radius
