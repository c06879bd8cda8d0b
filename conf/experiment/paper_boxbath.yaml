# @package _global_
# boxbath as in the paper: its sizes (the model defaults), absolute features, Adam at 1e-4 with the
# plateau schedule, on a GPU. Epochs: FluidFall 13 and RiceGrip 19 match the released checkpoints
# (epochs 12 and 18, counted from 0); BoxBath and FluidShake 5 is our assumption.
defaults:
  - override /env: boxbath
  - override /trainer: gpu

model:
  features: original
datamodule:
  batch_size: 4
  num_workers: 8
task:
  lr: 1.0e-4
  rollouts_per_validation: 5
trainer:
  max_epochs: 5
