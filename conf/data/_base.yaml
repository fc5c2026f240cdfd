# What every data source shares (data/synthetic.yaml and data/folder.yaml include it): how
# scans become batches. The values are `make train`'s; preset=paper sets batch 1 and every
# point.
_target_: semkp.data.KeypointDataModule
_recursive_: false
split: ${split}
aug: ${aug}
target: ${target}
keypoints: ${keypoints}
batch_size: 4
eval_batch_size: null   # null = batch_size; scans of one batch must have equal point counts
train_points: 8192      # points drawn per training scan after augmentation; val/test: every point
num_workers: 2
seed: ${oc.select:seed,0}
pin_memory: false
test_curve: 0           # test scans also evaluated every epoch (curve test_curve/loss, the
                        # paper's figure); 0 off, -1 every one; never used to pick a checkpoint
