# @package _global_
# FluidFall on a CPU (common.yaml): 10000 steps (about 20 minutes on one thread), 200 simulated
# rollouts (made first where there are none; 14 s). LayerNorm and the weights' moving average make the
# seeds agree within 1.1x on FleX, at a third of the former 30000 steps (docs/recipes.md).
defaults:
  - common
  - /callbacks/average@callbacks.ema: ema

bootstrap_rollouts: 200
model:
  layer_norm: true
trainer:
  max_steps: 10000
