# @package _global_
# A few steps of everything, with logging and checkpoints still on.
trainer:
  max_epochs: 1
  limit_train_batches: 3
  limit_val_batches: 2
  log_every_n_steps: 1
datamodule:
  batch_size: 2
  num_workers: 0
