# python -m dpi.train env=<env> [model=<model>] [trainer=cpu|gpu|ddp] [logger=csv|wandb|tensorboard|many|none]
defaults:
  - env: fluidfall
  - model: dpi
  - datamodule: rollouts
  - task: dynamics
  - trainer: cpu
  - logger: csv
  - callbacks: default
  - paths: default
  - hydra: default
  - experiment: null
  - debug: null
  - _self_

seed: 0
threads: 1                   # torch CPU threads; one thread per process is the robust choice on few cores
eval_rollouts: null          # valid rollouts in the final evaluation (null: all)
# Where <data_dir>/<env> has no rollout files yet: until the simulator lands, they are imported from
# the original FleX rollouts here (train: all but the last rollout, valid: the last).
reference_dir: ${paths.root_dir}/../shared/reference/dpi-net-flex
