# @package _global_
# python -m dpi.train -m hparams_search=boxbath (common.yaml): the BoxBath recipe's rate, noise, warm-up,
# pushforward and width. Data first, the recipe's 54 train rollouts and 10 valid ones:
#   python -m dpi.generate env=boxbath generate.n_rollouts=64 generate.valid_rollouts=10
defaults:
  - common
  - override /env: boxbath

hydra:
  sweeper:
    params:
      task.lr: tag(log, interval(3.0e-4, 3.0e-3))
      task.velocity_noise: tag(log, interval(0.01, 0.08))
      task.position_noise: choice(0.0, 1.0e-4, 3.0e-4)
      task.lr_warmup_steps: choice(0, 200)
      task.pushforward: choice(1, 3, 6)
      model.effect: choice(48, 64, 96)
