# python -m semkp.synthesize [out=DIR] [synthetic=tiny] [n_jobs=2] [render=true]
#   [synthetic.cohorts.train=10] [synthetic.seed=1] [~synthetic.cohorts.test]
# (cohorts={...} merges into the preset's cohorts; ~synthetic.cohorts.NAME drops one)
# Writes OUT/<cohort>/{clouds,annotations,preprocessed_data}/ for every cohort of the
# generator config (conf/synthetic/*.yaml); out=null uses the cache folder that
# `semkp.train` reads (CACHE/<config digest>).
defaults:
  - synthetic: default
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

out: null           # output ROOT; null = the shared cache (see cache_dir)
cache_dir: null     # null = $SEMKP_CACHE or ~/.cache/semkp/synthetic
n_jobs: 1           # scans in parallel (joblib); results do not depend on it
render: false       # also write ROOT/<cohort>/renders/NAME.png (three views)
preprocess: true    # run semkp.preprocess on each cohort (geodesics, npz)
overwrite: false    # regenerate scans that already exist
progress: true

hydra:
  run:
    dir: .
  output_subdir: null
