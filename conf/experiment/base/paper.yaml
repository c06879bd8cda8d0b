# @package _global_
# What every paper_<env> preset shares: the paper's sizes (the model defaults), absolute features,
# Adam at 1e-4 with the plateau schedule, on a GPU.
defaults:
  - override /recipe: null   # the paper's settings are the group defaults
  - override /trainer: gpu

model:
  features: original
datamodule:
  batch_size: 4
  num_workers: 8
task:
  lr: 1.0e-4
  rollouts_per_validation: 5
