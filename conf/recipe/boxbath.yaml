# @package _global_
# BoxBath on a CPU (common.yaml): what holds its rollouts (docs/recipes.md).
defaults:
  - common
  - /callbacks/average@callbacks.ema: ema  # with the weights' moving average the seeds agree (docs/recipes.md)

model:
  motion_scale: isotropic    # one velocity scale for all axes
  layer_norm: true           # with the average, every seed's FleX error within 1.2x of the others'
  face_range: 1.0            # m: a particle reads its height above the floor, so the column's collapse is learnt
task:
  rollouts_per_validation: 2 # the checkpoint is chosen on these: one rollout picks by luck
  velocity_noise: 0.03       # m/s random-walk input noise: without it the rollouts drifted
  pushforward: 3             # train on up to 3 steps of its own predictions: the fluid no longer drifts off
trainer:
  max_steps: 2000           # about 15 minutes on one thread: its graphs are the largest
