# @package _global_
# FluidShake on a CPU (common.yaml), 6000 steps. What holds its rollouts (docs/results.md): one
# velocity scale for all axes (the fluid barely moves along z), input noise and training on up to 6
# steps of its own predictions.
defaults:
  - common

model:
  motion_scale: isotropic
task:
  velocity_noise: 0.05         # m/s (0.03: FleX 0.151; docs/results.md)
  pushforward: 6               # up to 6 steps of its own predictions (3: FleX 0.151, 6: 0.070)
  rollouts_per_validation: 2   # the checkpoint is chosen on these: one rollout picks by luck
trainer:
  max_steps: 6000
