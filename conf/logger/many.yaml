# CSV, TensorBoard and wandb at once; switch one off with e.g. logger.wandb=null.
defaults:
  - csv
  - tensorboard
  - wandb
