# @package _global_
# boxbath with its CPU recipe (recipe/boxbath.yaml): the same as `env=boxbath`, named for sweeps that build on it.
defaults:
  - override /env: boxbath
