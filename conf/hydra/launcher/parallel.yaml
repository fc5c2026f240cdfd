# Local parallel jobs (hydra-joblib-launcher, `pip install -e '.[sweep]'`): n_jobs
# processes, each running one job at a time. A job already uses 1 + data.num_workers
# cores (torch_threads: auto), so n_jobs ~ cores / (data.num_workers + 1); on a 2-core
# machine the basic launcher is as fast. Example, a 16-core box:
#   python -m semkp.train experiment=ablation_aug preset=cpu_sweep hydra/launcher=parallel \
#     hydra.launcher.n_jobs=5 data.num_workers=2
defaults:
  - joblib
  - _self_

n_jobs: 2
backend: loky      # separate processes: torch and the loader workers stay per job
prefer: processes
verbose: 0
