# @package _global_
# The paper's Table 1 at CPU scale: every model of an env trains with the env's recipe as typed (its steps
# and loader worker), seeds 0, 1 and 2. IN applies to FluidFall only (the complete graph): its jobs on the
# other envs are recorded as not applicable. Run in parts with env=<env> (joblib: hydra.launcher.n_jobs=2, as
# the loader worker leaves the cores room for one job by the launcher's own count); data first:
# python -m dpi.generate env=<env> generate.n_rollouts=<bootstrap_rollouts>
sweep_name: table1_cpu
hydra:
  sweeper:
    params:
      env: fluidfall,boxbath,fluidshake,ricegrip
      model: in,hrn,dpi_nohier,dpi,constant_velocity
      seed: 0,1,2
