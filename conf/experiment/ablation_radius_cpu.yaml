# @package _global_
# The paper's neighbourhood-radius ablation on RiceGrip at CPU scale: its recipe (cpu_ricegrip), the same
# steps for every point, d alone varies. Data first: python -m dpi.generate env=ricegrip generate.n_rollouts=60
defaults:
  - cpu_ricegrip

sweep_name: ablation_radius_cpu
datamodule:
  num_workers: 0             # parallel jobs use the cores better than a loader worker each
hydra:
  sweeper:
    params:
      env.neighbor_radius: 0.04,0.06,0.08,0.10,0.12
