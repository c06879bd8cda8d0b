# @package _global_
# FluidFall on a CPU (base/cpu.yaml): 30 minutes on one thread, 200 simulated rollouts (made first
# where there are none; 14 s). Judged on FleX's rollouts this reaches the released checkpoint's error
# (docs/results.md: FluidFall against FleX).
defaults:
  - base/cpu
  - override /env: fluidfall

bootstrap_rollouts: 200
trainer:
  max_time: "00:00:30:00"
