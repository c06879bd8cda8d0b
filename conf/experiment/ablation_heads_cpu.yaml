# @package _global_
# Material-specific against unified motion predictors on BoxBath with its recipe (cpu_boxbath), seeds 0, 1
# and 2. Data first: python -m dpi.generate env=boxbath generate.n_rollouts=60
defaults:
  - cpu_boxbath

sweep_name: ablation_heads_cpu
hydra:
  sweeper:
    params:
      model.heads: material,unified
      seed: 0,1,2
