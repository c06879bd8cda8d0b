# @package _global_
# The paper's Table 1 at CPU scale: every env's recipe, with fewer steps (below) so that the 40 jobs fit
# in about 4 hours on 2 cores; the same steps for every model of an env. IN applies to FluidFall only
# (the complete graph): its jobs on the other envs are recorded as not applicable. Run in parts with
# env=<env>; data first: python -m dpi.generate env=<env> generate.n_rollouts=<bootstrap_rollouts>
sweep_name: table1_cpu
datamodule:
  num_workers: 0             # parallel jobs use the cores better than a loader worker each
table1_steps: {fluidfall: 6000, boxbath: 2000, fluidshake: 3000, ricegrip: 3000}
trainer:
  max_steps: ${table1_steps.${env.name}}
hydra:
  sweeper:
    params:
      env: fluidfall,boxbath,fluidshake,ricegrip
      model: in,hrn,dpi_nohier,dpi,constant_velocity
      seed: 0,1
