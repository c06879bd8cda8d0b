# @package _global_
# ricegrip with its CPU recipe (recipe/ricegrip.yaml): the same as `env=ricegrip`, named for sweeps that build on it.
defaults:
  - override /env: ricegrip
