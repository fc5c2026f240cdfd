_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
min_epochs: 1
max_epochs: 40            # `make train`; preset=paper: 50, preset=cpu_sweep: its sweep_epochs
accelerator: cpu
devices: 1
check_val_every_n_epoch: 1
log_every_n_steps: 10
deterministic: false
enable_model_summary: true
