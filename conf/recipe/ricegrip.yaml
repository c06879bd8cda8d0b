# @package _global_
# RiceGrip on a CPU (common.yaml): what holds its rollouts (docs/recipes.md).
defaults:
  - common
  # with the weights' average no late validation is above constant velocity's (docs/recipes.md)
  - /callbacks/average@callbacks.ema: ema

model:
  motion_scale: isotropic    # one velocity scale for all axes
  layer_norm: true           # without it every seed's validations diverge (docs/recipes.md)
task:
  rollouts_per_validation: 2
  velocity_noise: 0.02       # m/s random-walk input noise: without it rollouts drift
  pushforward: 3             # train on up to 3 steps of its own predictions
