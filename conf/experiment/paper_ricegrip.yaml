# @package _global_
# ricegrip as in the paper (base/paper.yaml); 19 epochs matches the released checkpoint (epoch 18, counted from 0).
defaults:
  - base/paper
  - override /env: ricegrip

trainer:
  max_epochs: 19
