# @package _global_
# FluidFall on a CPU (common.yaml): 30000 steps (about 30 minutes on one thread), 200 simulated
# rollouts (made first where there are none; 14 s). Judged on FleX's rollouts this reaches the
# released checkpoint's error (docs/results.md).
defaults:
  - common

bootstrap_rollouts: 200
trainer:
  max_steps: 30000
