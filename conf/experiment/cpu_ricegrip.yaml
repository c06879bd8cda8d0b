# @package _global_
# RiceGrip on a CPU: a 64-wide DPI-Net, 15 minutes of training on one thread.
defaults:
  - override /env: ricegrip

model:
  particle_hidden: 64
  relation_hidden: 64
  effect: 64
  motion_scale: isotropic    # one velocity scale for all axes, as FluidShake (README: Training on a CPU)
datamodule:
  batch_size: 4
task:
  lr: 1.0e-3
  lr_patience: 3
  rollouts_per_validation: 2
  velocity_noise: 0.02       # random-walk input noise (m/s): without it rollouts drift (README)
  pushforward: 3             # train on up to 3 steps of its own predictions
trainer:
  max_epochs: 1000
  max_time: "00:00:15:00"
  limit_val_batches: 25
  val_check_interval: 0.25   # four validations (with a valid rollout) per epoch
callbacks:
  model_checkpoint:
    monitor: valid/rollout_mse
