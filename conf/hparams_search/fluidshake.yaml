# @package _global_
# python -m dpi.train -m hparams_search=fluidshake (common.yaml): the FluidShake recipe's rate, noise,
# warm-up, pushforward and width. Data first, the recipe's 54 train rollouts and 10 valid ones:
#   python -m dpi.generate env=fluidshake generate.n_rollouts=64 generate.valid_rollouts=10
defaults:
  - common
  - override /env: fluidshake

hydra:
  sweeper:
    params:
      task.lr: tag(log, interval(3.0e-4, 3.0e-3))
      task.velocity_noise: tag(log, interval(0.02, 0.1))
      task.position_noise: choice(0.0, 1.0e-4, 3.0e-4)
      task.lr_warmup_steps: choice(0, 200)
      task.pushforward: choice(3, 6, 9)
      model.effect: choice(48, 64, 96)
