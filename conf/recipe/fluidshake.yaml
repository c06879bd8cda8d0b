# @package _global_
# FluidShake on a CPU (common.yaml), 6000 steps. What holds its rollouts (docs/results.md): one
# velocity scale for all axes (the fluid barely moves along z) and training on its own predictions.
defaults:
  - common

model:
  motion_scale: isotropic
task:
  velocity_noise: 0.03
  pushforward: 3
  rollouts_per_validation: 2   # the checkpoint is chosen on these: one rollout picks by luck
trainer:
  max_steps: 6000
