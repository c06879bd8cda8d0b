# python -m dpi.generate env=<env> generate.n_rollouts=<R> paths.data_dir=<dir> [generate.workers=K] [seed=S]
defaults:
  - env: fluidfall
  - paths: default
  - hydra: default
  - _self_

seed: 0
generate:
  n_rollouts: 10             # in all; the last `valid_fraction` of them form the valid split
  valid_fraction: 0.1
  valid_rollouts: null       # a count of valid rollouts instead of the fraction (rollout k of a split is the same either way)
  workers: 1                 # processes, each running single-threaded kernels
  shard: 0                   # this machine's part of the rollouts: shard k of num_shards ...
  num_shards: 1              # ... writes <split>-<k>-of-<n>.h5 (readers take all shards of a split)
  particle_scale: 1.0        # particles per side times this (2 ** (1/3) doubles the particle count)
  backend: numba             # numba, or numpy (the slow oracle)
