# The embedded default: simulated rig scans, generated once and cached (semkp.synthetic).
# Pick the generator preset with `synthetic@data.source.generator=tiny`.
defaults:
  - /synthetic@source.generator: default
  - _self_

_target_: semkp.data.KeypointDataModule
_recursive_: false
source:
  kind: synthetic
  cache_dir: null     # null: $SEMKP_CACHE, else ~/.cache/semkp/synthetic (as semkp.synthesize)
  n_jobs: 2           # scans generated in parallel on first use (results do not depend on it)
split: ${split}
aug: ${aug}
target: ${target}
keypoints: ${keypoints}
batch_size: 4
eval_batch_size: null
train_points: 16384
num_workers: 2
seed: ${oc.select:seed,0}
pin_memory: false
test_curve: 0           # test scans also evaluated every epoch (curve test_curve/loss, the
                        # paper's figure); 0 off, -1 every one; never used to pick a checkpoint
