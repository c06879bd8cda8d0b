# @package _global_
# RiceGrip's CPU recipe on three consecutive grips of one object per rollout (as the original release):
# the model also sees objects that earlier grips deformed. The control checkpoint trains on it
# (dpi.control plans sequences of grips). Its rollouts live apart from the single-grip ones.
defaults:
  - override /env: ricegrip

env:
  randomization:
    grips_per_object: 3
paths:
  data_dir: ${paths.root_dir}/data/grips3
