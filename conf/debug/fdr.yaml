# @package _global_
# One train, val and test batch, no checkpoints or logs written by Lightning.
task_name: debug
trainer:
  fast_dev_run: true
