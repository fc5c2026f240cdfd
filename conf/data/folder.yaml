# A user's data in the original layout: data.source.root=ROOT (run semkp.preprocess first).
# Cohorts: ROOT/<train> and ROOT/<test> (each with preprocessed_data/*.npz, or the npz
# files directly); with test: null the training folder is split at random instead.
_target_: semkp.data.KeypointDataModule
_recursive_: false
source:
  kind: folder
  root: ???
  train: train          # subfolder of ROOT with the training cohort; null = ROOT itself
  test: test            # subfolder with the test cohort; null = random split of the training folder
  test_fraction: 0.2    # used when test is null
split: ${split}
aug: ${aug}
target: ${target}
keypoints: ${keypoints}
batch_size: 4
eval_batch_size: null   # null = batch_size; scans of one batch must have equal point counts
train_points: 16384     # points drawn per training scan after augmentation (see semkp.data)
num_workers: 2
seed: ${oc.select:seed,0}
pin_memory: false
test_curve: 0           # test scans also evaluated every epoch (curve test_curve/loss, the
                        # paper's figure); 0 off, -1 every one; never used to pick a checkpoint
