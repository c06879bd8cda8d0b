# @package _global_
# fluidfall as in the paper (base/paper.yaml); 13 epochs matches the released checkpoint (epoch 12, counted from 0).
defaults:
  - base/paper
  - override /env: fluidfall

trainer:
  max_epochs: 13
