# @package _global_
# fluidshake as in the paper (base/paper.yaml); 5 epochs an assumption: no checkpoint was released.
defaults:
  - base/paper
  - override /env: fluidshake

trainer:
  max_epochs: 5
