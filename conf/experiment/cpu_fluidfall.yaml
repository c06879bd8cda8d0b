# @package _global_
# fluidfall with its CPU recipe (recipe/fluidfall.yaml): the same as `env=fluidfall`, named for sweeps that build on it.
defaults:
  - override /env: fluidfall
