# @package _global_
# Material-specific against unified motion predictors on BoxBath at CPU scale (cpu_boxbath), the same steps
# for both. Data first: python -m dpi.generate env=boxbath generate.n_rollouts=60
defaults:
  - cpu_boxbath

sweep_name: ablation_heads_cpu
datamodule:
  num_workers: 0             # parallel jobs use the cores better than a loader worker each
hydra:
  sweeper:
    params:
      model.heads: material,unified
