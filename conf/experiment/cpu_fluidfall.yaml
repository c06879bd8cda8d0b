# @package _global_
# FluidFall on a CPU (base/cpu.yaml): 15 minutes on one thread.
defaults:
  - base/cpu
  - override /env: fluidfall
