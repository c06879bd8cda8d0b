# @package _global_
# The paper's propagation-step ablation (L) on RiceGrip at CPU scale: its recipe (cpu_ricegrip), the same
# steps for every point, L alone varies. Data first: python -m dpi.generate env=ricegrip generate.n_rollouts=60
defaults:
  - cpu_ricegrip

sweep_name: ablation_pstep_cpu
datamodule:
  num_workers: 0             # parallel jobs use the cores better than a loader worker each
hydra:
  sweeper:
    params:
      model.propagation_steps: 1,2,3,4,5
