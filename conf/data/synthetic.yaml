# The embedded default: simulated rig scans, generated once and cached (semkp.synthetic).
# Pick the generator preset with `synthetic@data.source.generator=tiny`.
defaults:
  - _base
  - /synthetic@source.generator: default
  - _self_

source:
  kind: synthetic
  cache_dir: null     # null: $SEMKP_CACHE, else ~/.cache/semkp/synthetic (as semkp.synthesize)
  n_jobs: 2           # scans generated in parallel on first use (results do not depend on it)
