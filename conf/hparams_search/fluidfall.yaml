# @package _global_
# python -m dpi.train -m hparams_search=fluidfall (common.yaml): the FluidFall recipe's rate, noise,
# warm-up, pushforward and width. Data first, the recipe's 180 train rollouts and 20 valid ones:
#   python -m dpi.generate env=fluidfall generate.n_rollouts=200
defaults:
  - common
  - override /env: fluidfall

bootstrap_rollouts: 200      # the recipe's 180 train rollouts and 20 valid ones
bootstrap_valid_rollouts: 20

hydra:
  sweeper:
    params:
      task.lr: tag(log, interval(3.0e-4, 3.0e-3))
      task.velocity_noise: choice(0.0, 0.01, 0.03)
      task.position_noise: choice(0.0, 1.0e-4, 3.0e-4)
      task.lr_warmup_steps: choice(0, 200)
      task.pushforward: choice(0, 3)
      model.effect: choice(48, 64, 96)
