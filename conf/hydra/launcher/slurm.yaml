# SLURM through submitit (hydra-submitit-launcher, `pip install -e '.[sweep]'`): one
# array job per sweep, one GPU per job. Add `trainer=gpu`:
#   python -m semkp.train experiment=table_rmse trainer=gpu hydra/launcher=slurm \
#     hydra.launcher.partition=gpu [hydra.launcher.account=...]
# Directories: each job writes hydra.sweep.dir/<job number> (its number in the sweep,
# never shared), submitit's logs and pickles go to hydra.sweep.dir/.submitit/<slurm
# job id>. Two sweeps started in the same second would share hydra.sweep.dir; give one
# `hydra.sweep.dir=...` (or wait a second) if you script submissions.
defaults:
  - submitit_slurm
  - _self_

nodes: 1
tasks_per_node: 1      # Lightning runs one process per job (trainer.devices=1)
gpus_per_node: 1       # one GPU per job
cpus_per_task: 8       # torch thread + DataLoader workers (raise data.num_workers to match)
mem_gb: 32
timeout_min: 720       # 150 epochs of KPConv at batch 1 fit in well under 12 h on one GPU
array_parallelism: 16  # jobs running at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
setup: null            # e.g. ["module load cuda", "source .venv/bin/activate"]
