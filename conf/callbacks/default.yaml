model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch_{epoch:03d}"
  monitor: val/kp_rmse
  mode: min
  save_last: false      # last.ckpt: see last_checkpoint below
  auto_insert_metric_name: false
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
# last.ckpt after EVERY epoch, for resuming (ckpt_path=last, resume=RUN_DIR): since
# Lightning 2.6 model_checkpoint's save_last writes it only in epochs that improved
# val/kp_rmse, so a resumed run would go back to the best epoch and redo the others.
last_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  every_n_epochs: 1
  enable_version_counter: false
