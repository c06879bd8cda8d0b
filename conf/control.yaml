# python -m dpi.control env=<fluidshake|ricegrip> [ckpt=<.ckpt>] [control.episodes=N] [control.methods=[...]]
# Plans with the checkpoint's model (by default the env's shipped one), executes in the simulator, scores by the Chamfer distance to a
# target (docs/control.md). The env's own settings are in control_env/<env>.yaml.
defaults:
  - paths: default
  - hydra: default
  - env: ???
  - control_env: ${env}
  - _self_

ckpt: pretrained:${env.name}   # or a .ckpt path
threads: 1                   # torch CPU threads
control:
  episodes: 10
  first_episode: 0           # episodes first_episode .. first_episode + episodes - 1 (to split a run)
  seed: 0                    # episode k's start and target come from (seed, k); its candidates too
  samples: 20                # random shooting's candidates
  lr: 0.003                  # trajectory optimisation: RMSprop's learning rate
  batch: 20                  # candidates per model call (one batch: 1.0-1.9x one at a time at 1 thread, docs/control.md)
  id_iterations: 10          # rs_to_id: Adam steps on the parameters after each executed part (one batch of its steps each)
  id_lr: 0.05
  figures: true              # a picture per episode: target and each method's result

hydra:
  run:
    # the first episode in the name: the parts of a split run, started together, write apart
    dir: ${paths.outputs_dir}/control/${env.name}/${now:%Y-%m-%d_%H-%M-%S}_from${control.first_episode}
