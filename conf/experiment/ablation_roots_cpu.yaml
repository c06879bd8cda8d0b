# @package _global_
# The paper's roots ablation on RiceGrip at CPU scale: its recipe (cpu_ricegrip), the same steps for every
# point, the roots per object alone vary. Data first: python -m dpi.generate env=ricegrip generate.n_rollouts=60
defaults:
  - cpu_ricegrip

sweep_name: ablation_roots_cpu
datamodule:
  num_workers: 0             # parallel jobs use the cores better than a loader worker each
hydra:
  sweeper:
    params:
      model.roots: 5,10,20,30,50
