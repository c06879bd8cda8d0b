# @package _global_
# boxbath as in the paper (base/paper.yaml); 5 epochs an assumption: no checkpoint was released.
defaults:
  - base/paper
  - override /env: boxbath

trainer:
  max_epochs: 5
