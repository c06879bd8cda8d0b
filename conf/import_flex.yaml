# python -m dpi.import_flex src=<a data_<Env> dir> env=<env> out=<dir>
defaults:
  - env: fluidfall
  - paths: default
  - hydra: default
  - _self_

src: ???                     # the original layout: <src>/<split>/<rollout>/<frame>.h5
out: ${paths.data_dir}       # writes <out>/<env>/<split>.h5
splits: [train, valid]       # splits converted where <src>/<split> exists
# Instead of `splits`: regroup one source split's rollouts, e.g.
# {train: {from: valid, rollouts: [0, 1]}, valid: {from: valid, rollouts: [2]}}
regroup: null
