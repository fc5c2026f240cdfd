# The paper's augmentations (Falque et al., ICRA 2023, Sec. III-D), all off.
# Every file of this group has this one shape: per part `enabled` and its parameters
# (semkp.augment.check_config rejects unknown keys). The other files switch parts on,
# e.g. `aug=scale`, `aug=all`, `aug=all aug.dropout.keep_prob=0.8` (the original code).
calibration:            # per camera: rotation about its points' centroid, and a shift
  # The paper's size. It is several times a well-calibrated rig's residual (registration
  # p95 ~7 mm): on the synthetic default, 0.003 rad / 0.003 m gave KPConv 0.37 cm lower
  # test RMSE than this size (experiments/RESULTS.md, "the calibration noise's size").
  enabled: false
  rotation_sigma: 0.03  # rad, sd of each rotation-vector component
  translation_sigma: 0.02  # m, sd per axis
dropout:                # drop all points of a camera (missing frames); never all cameras
  enabled: false
  keep_prob: 0.95       # paper; the original implementation used 0.8
scale:                  # T_scale = diag(sx, sy, sz), each ~ N(1, sigma)
  enabled: false
  sigma: 0.1
flip:                   # mirror x, relabel left <-> right (schema's flip_permutation)
  enabled: false
  prob: 0.5
shear_sideway:          # y' = y + tan(theta) x, theta ~ N(0, theta_sigma)
  enabled: false
  theta_sigma: 0.15707963267948966  # pi/20 rad
shear_forward:          # y' = y + tan(theta) z, theta ~ N(0, theta_sigma)
  enabled: false
  theta_sigma: 0.15707963267948966  # pi/20 rad
# Not the paper's (semkp/augment_cloud_end.py): where the cloud ends. Real scans end just
# below the leg tops, with a few stray points further down (docs/RIG.md); these teach a
# model not to read a leg top off the cloud's lower edge. Their own random stream: off,
# every other part draws as before. aug=all_cloud_end switches both on over aug=all.
# Measured once (experiments/HISTORY.md, "Strays and cut as a training augmentation"): no gain over aug=all at these settings.
strays:                 # flying-pixel trails and a far-side glimpse added below the body
  enabled: false        # (semkp.augment.below_legs.add_strays); their target heat is 0
  max_share: 0.01       # share of the scan's points added, uniform in [0, max_share]
cut:                    # every point below (mean leg-top height - depth) removed
  enabled: false        # (keypoint points always kept)
  prob: 0.5             # share of the training samples cut
  depth: [0.0, 0.3]     # m, uniform
# Not the paper's (semkp/augment/occlusion.py): a keypoint's main cameras dropped. The
# paper's dropout (each camera alone, 5 %) drops both cameras that see a keypoint most in
# ~0.25 % of the samples per keypoint; this part trains the network on such holes, the
# robustness fault drop_keypoint's edit. Its own random stream: off, every other part
# draws as before.
occlusion:
  enabled: false
  prob: 0.5             # share of the training samples with one keypoint (uniform) occluded
  cameras: [1, 2]       # k, uniform from this list: the k cameras holding most points near it
  radius: 0.10          # m: "near" (robustness's affected radius)
