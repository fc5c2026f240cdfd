# Run dirs that never collide: time stamp + a job number in multirun.
run:
  dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d}_${now:%H-%M-%S}
sweep:
  dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d}_${now:%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
# The CLI exits 1 naming a multirun's failed jobs; they may run in other processes
# (joblib, SLURM), so it reads their status.json when the multirun ends.
callbacks:
  sweep_failures:
    _target_: semkp.sweep_status.SweepFailures
