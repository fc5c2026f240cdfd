# @package _global_
# A few batches per stage and 3 epochs: the whole loop, quickly.
task_name: debug
trainer:
  max_epochs: 3
  limit_train_batches: 3
  limit_val_batches: 2
  limit_test_batches: 2
