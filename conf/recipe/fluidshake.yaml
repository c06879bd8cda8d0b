# @package _global_
# FluidShake on a CPU (common.yaml), 3000 steps. What holds its rollouts (docs/recipes.md): one
# velocity scale for all axes (the fluid barely moves along z), input noise, training on up to 6 steps
# of its own predictions towards a fifth of the way back to the truth, LayerNorm, the weights' average,
# and predictions kept inside the box.
defaults:
  - common
  - /callbacks/average@callbacks.ema: ema

model:
  motion_scale: isotropic
  layer_norm: true
  contain: true                # predicted particles moved back out of the box's walls and the floor
task:
  velocity_noise: 0.05         # m/s (0.03: FleX 0.151; docs/results.md)
  pushforward: 6               # up to 6 steps of its own predictions (3: FleX 0.151, 6: 0.070)
  pushforward_pull: 0.2        # their targets take a fifth of the drift back (1: validations diverge)
  rollouts_per_validation: 2   # the checkpoint is chosen on these: one rollout picks by luck
trainer:
  max_steps: 3000
  val_check_interval: 0.1852   # of an epoch (4050 steps on 54 rollouts): a validation every 750 steps
