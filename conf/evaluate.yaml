# python -m dpi.evaluate ckpt=<.ckpt or original .pth> [env=<env>] [data=<dir>] [split=valid]
defaults:
  - env: fluidfall
  - model: dpi
  - paths: default
  - hydra: default
  - _self_

ckpt: ???
data: ${paths.data_dir}      # project data dir, or an original layout dir (data_<Env>)
split: valid
max_rollouts: null           # null: every rollout of the split
neighbor_backend: kdtree
threads: 1
