# python -m dpi.train env=<env> [model=<model>] [trainer=cpu|gpu|ddp] [logger=csv|wandb|tensorboard|many|none]
defaults:
  - _self_                   # first, so experiment and debug files can override the keys below
  - env: fluidfall
  - model: dpi
  - datamodule: rollouts
  - task: dynamics
  - trainer: cpu
  - logger: csv
  - callbacks: default
  - paths: default
  - hydra: default
  - recipe: ${env}
  - experiment: null
  - hparams_search: null     # an Optuna search over the recipe (python -m dpi.train -m hparams_search=<env>)
  - debug: null

seed: 0
ckpt_path: null              # a checkpoint to resume from (<run dir>/checkpoints/last.ckpt or interrupted.ckpt)
threads: 1                   # torch CPU threads; one thread per process is the robust choice on few cores
sweep_name: null             # set by sweep experiments: names their multirun dir and the dashboard group
select_on: valid/loss        # the metric that picks the best checkpoint (callbacks.model_checkpoint)
eval_rollouts: null          # valid rollouts in the final evaluation (null: all)
optimized_metric: null       # a metric of the run that dpi.train returns (hparams_search: the sweeper's objective)
search_valid_rollouts: 0     # the least valid rollouts the run needs (hparams_search: 10)
# Where <data_dir>/<env> has no rollout files yet, dpi.train makes them first: `simulate` runs the
# simulator for `bootstrap_rollouts` rollouts; `reference` imports the original FleX rollouts in
# `reference_dir` (train: all but the last, valid: the last).
bootstrap: simulate
bootstrap_rollouts: 20
bootstrap_valid_rollouts: null  # of those, valid ones (null: the generator's valid_fraction)
# The original release's FleX rollouts (data_<Env> folders; README: The original FleX data). Where the env's are
# present, training ends with their rollout metrics too (flex/...); flex_eval=false skips that.
reference_dir: ${oc.env:DPI_REFERENCE,${paths.root_dir}/data/flex}
flex_eval: true
