# @package _global_
# fluidshake with its CPU recipe (recipe/fluidshake.yaml): the same as `env=fluidshake`, named for sweeps that build on it.
defaults:
  - override /env: fluidshake
