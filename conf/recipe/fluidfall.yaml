# @package _global_
# FluidFall on a CPU (common.yaml): 30 minutes on one thread, 200 simulated rollouts (made first
# where there are none; 14 s). Judged on FleX's rollouts this reaches the released checkpoint's error
# (docs/results.md: 7.7e-4 and 8.6e-4 over two seeds, the released 8.16e-4).
defaults:
  - common

bootstrap_rollouts: 200
trainer:
  max_time: "00:00:30:00"
