# @package _global_
# FluidShake on a CPU: a 64-wide DPI-Net, 20 minutes of training on both cores (the most the CPU
# presets may take). What holds its rollouts (README, Training on a CPU): one velocity scale for all
# axes (the fluid barely moves along z) and training on its own predictions of up to 3 steps.
defaults:
  - override /env: fluidshake

model:
  particle_hidden: 64
  relation_hidden: 64
  effect: 64
  motion_scale: isotropic
datamodule:
  batch_size: 4
threads: 2
task:
  velocity_noise: 0.03
  pushforward: 3
  lr: 1.0e-3
  lr_patience: 3
  rollouts_per_validation: 2   # the checkpoint is chosen on these: one rollout picks by luck
trainer:
  max_epochs: 1000
  max_time: "00:00:20:00"
  limit_val_batches: 25
  val_check_interval: 0.25   # four validations (with valid rollouts) per epoch
callbacks:
  model_checkpoint:
    monitor: valid/rollout_mse
