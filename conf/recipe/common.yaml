# @package _global_
# What every env's CPU recipe shares: a 64-wide DPI-Net, 4000 steps (about 15 minutes on one thread),
# 60 simulated rollouts, checkpoints chosen on valid rollouts (docs/results.md).
bootstrap_rollouts: 60
model:
  particle_hidden: 64
  relation_hidden: 64
  effect: 64
datamodule:
  batch_size: 4
  num_workers: 1             # builds batches and takes pushforward steps beside training (a second core)
task:
  lr: 1.0e-3
  lr_patience: 3
  rollouts_per_validation: 1
trainer:
  max_epochs: 1000
  max_steps: 4000            # a fixed budget of steps, so the result does not depend on the machine's load
  limit_val_batches: 25
  val_check_interval: 0.25   # four validations (with valid rollouts) per epoch
select_on: valid/rollout_mse
