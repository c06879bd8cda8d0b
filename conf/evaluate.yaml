# python -m dpi.evaluate ckpt=<.ckpt> [data=<dir> | flex=true] [split=valid] [device=cpu] [precision=bf16]
# A project checkpoint carries its env and model. An original release checkpoint (.pth) needs env=<env>
# and the model settings it was trained with (model=dpi model.roots=...).
defaults:
  - env: null
  - model: dpi
  - paths: default
  - hydra: default
  - _self_

ckpt: ???
data: ${paths.data_dir}      # project data dir (<data>/<env>/<split>.h5), or an original layout dir (data_<Env>)
flex: false                  # true: the env's FleX rollouts in reference_dir instead of `data`
reference_dir: ${oc.env:DPI_REFERENCE,${paths.root_dir}/data/flex}
split: valid
max_rollouts: null           # null: every rollout of the split
neighbor_backend: grid
device: cpu                  # where the model and its graphs run (cpu, cuda, cuda:1, ...)
threads: 1
precision: null              # float32 or bf16 (the propagation stages under bfloat16 autocast); null: the checkpoint's own
contain: null                # true / false: predictions kept inside the container (model.contain); null: the checkpoint's own
