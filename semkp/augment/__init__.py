"""Augmentation of training scans: the paper's augmentations, the target update and the
cloud-end parts (strays, a cut below the legs).

- `params`: what one augmentation is (`AugmentParams`, its matrix T and T's factors
  `scale_matrix`, `flip_matrix`, `shear_side_matrix`, `shear_forward_matrix`), the aug config
  (`PARTS`, `CLOUD_END`, `defaults`, `check_config`) and its draw (`sample_params`);
- `transforms`: the vectorised pieces (Rodrigues rotations, the per-camera calibration
  noise `camera_affine`, the target update);
- `pipeline`: the targets (`compute_targets`) and applying them in order (`apply`,
  `augment`: draw and apply);
- `below_legs`: the edits of the region below the leg tops (`add_strays`, `cut_below`),
  shared by the cloud-end augmentation and the robustness faults;
- `cloud_end`: the cloud-end augmentation itself (`augment_cloud_end`);
- `occlusion`: a keypoint's main cameras dropped (`augment_occlusion`, `main_cameras`:
  the ranking the robustness fault drop_keypoint uses too).

The parameters import nothing of the transforms; the transforms read the parameters.
"""
from semkp.augment.params import (CLOUD_END, OCCLUSION, PARTS, AugmentParams, check_config, defaults,
                                  flip_matrix, sample_params, scale_matrix, shear_forward_matrix,
                                  shear_side_matrix)
from semkp.augment.transforms import camera_affine, camera_rows, rodrigues, target_update
from semkp.augment.pipeline import apply, augment, compute_targets, target_config
from semkp.augment.below_legs import add_strays, cut_below, cut_mask, leg_indices
from semkp.augment.cloud_end import augment_cloud_end
from semkp.augment.occlusion import augment_occlusion, main_cameras

__all__ = ["CLOUD_END", "OCCLUSION", "PARTS", "AugmentParams", "check_config", "defaults", "sample_params",
           "camera_affine", "camera_rows", "flip_matrix", "rodrigues", "scale_matrix",
           "shear_forward_matrix", "shear_side_matrix", "target_update", "apply", "augment",
           "compute_targets", "target_config", "add_strays", "cut_below", "cut_mask",
           "leg_indices", "augment_cloud_end", "augment_occlusion", "main_cameras"]
