run:
  dir: ${paths.outputs_dir}/${hydra.job.name}/${env.name}/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: ${paths.outputs_dir}/multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
job:
  chdir: false
