# python -m dpi.train env=<env> [model=<model>] [trainer=cpu|gpu|ddp] [logger=csv|wandb|tensorboard|many|none]
defaults:
  - env: fluidfall
  - model: dpi
  - datamodule: rollouts
  - trainer: cpu
  - logger: csv
  - callbacks: default
  - paths: default
  - hydra: default
  - experiment: null
  - debug: null
  - _self_

seed: 0
