# @package _global_
# python -m dpi.train -m hparams_search=ricegrip (common.yaml): the RiceGrip recipe's rate, noise, warm-up,
# pushforward and width. Data first, the recipe's 54 train rollouts and 10 valid ones:
#   python -m dpi.generate env=ricegrip generate.n_rollouts=64 generate.valid_rollouts=10
defaults:
  - common
  - override /env: ricegrip

hydra:
  sweeper:
    params:
      task.lr: tag(log, interval(3.0e-4, 3.0e-3))
      task.velocity_noise: tag(log, interval(0.005, 0.05))
      task.position_noise: choice(0.0, 1.0e-4, 3.0e-4)
      task.lr_warmup_steps: choice(0, 200)
      task.pushforward: choice(1, 3)
      model.effect: choice(48, 64, 96)
