# @package _global_
# FluidShake on a CPU: a 64-wide DPI-Net, 20 minutes of training on both cores (the most the CPU
# presets may take; FluidShake needs it most: 0.36 against 0.73 with 15 minutes on one thread).
defaults:
  - override /env: fluidshake

model:
  particle_hidden: 64
  relation_hidden: 64
  effect: 64
datamodule:
  batch_size: 4
threads: 2
task:
  velocity_noise: 0.03
  lr: 1.0e-3
  lr_patience: 3
  rollouts_per_validation: 1
trainer:
  max_epochs: 1000
  max_time: "00:00:20:00"
  limit_val_batches: 25
  val_check_interval: 0.25   # four validations (with a valid rollout) per epoch
callbacks:
  model_checkpoint:
    monitor: valid/rollout_mse
