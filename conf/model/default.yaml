_target_: semkp.module.KeypointModule
optimizer: ${optim.optimizer}
scheduler: ${optim.scheduler}
keypoint_names: ${keypoints.names}
image_every_n_epochs: 5     # TensorBoard picture of predicted vs target heat
log_cloud: true             # ... and the cloud coloured by predicted heat (MESHES tab)
pck_cm: [5.0, 10.0]
refine_radius: 0.03          # metres: test/refined/* uses semkp.inference.keypoints' refined extraction (as evaluate)
test_mirror: true           # test/* (and the shape decoder's fit) on heats averaged with the mirrored scan's, as inference decodes them (semkp.models.mirror)
shape_decoder: true         # fit the keypoint shape model when testing (semkp.shape): test/shape/*, stored in the checkpoints
shape_refine: true          # ... and choose its joint refinement's variance on validation too (false: none; docs/shape.md)
shape_fit: true             # ... and the heat fit's radius at that variance (false: none; docs/shape.md)
shape_build_sigma: 0.1      # ... its covariance widened by a per-axis scale of this sd, aug=all's scale.sigma (0: the herd's own; docs/shape.md)
shape_fit_peak: local       # ... and how that fit reads the heats: local | free | hole | blend (its share chosen on validation; docs/shape.md)
shape_cameras: true         # ... and store the rig's camera table from the validation scans: a scan that misses cameras is read for it (false: none; docs/shape.md)
shape_refine_after_fit: true   # ... and choose the joint refinement's variance again after the heat fit, the lost keypoint's weight scaled (the default since the thirty-eighth: docs/shape.md)
shape_refine_hit_first: true   # ... with shape_refine_after_fit: a keypoint the missing-camera reading reads as hit keeps the first variance (false: the thirty-fifth's, not adopted; docs/shape.md)
scheduler_interval: epoch   # the LR schedule steps per epoch (optim T_max: epochs) or per step (T_max: steps)
