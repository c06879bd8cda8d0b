# @package _global_
# What every env's search shares (hparams_search/<env>.yaml): hydra-optuna-sweeper's TPE sampler with its
# study in a SQLite file, so that the same command after a stop resumes it (dpi.search.ResumeStudy); trials
# on the joblib launcher, as many at a time as the cores hold (two on 2 cores).
# Each trial is the env's recipe at its step budget; its objective (`optimized_metric`, what dpi.train
# returns) is the rollout MSE over all valid rollouts, at least `search_valid_rollouts` of them.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/launcher: joblib

optimized_metric: rollout_mse
search_valid_rollouts: 10
eval_rollouts: null          # the objective is over every valid rollout
flex_eval: false             # FleX's reference rollouts are the test, never the tuning set
sweep_name: search_${env.name}
bootstrap_rollouts: 64       # the data a search reads, made beforehand: the recipe's 54 train rollouts ...
bootstrap_valid_rollouts: 10 # ... and 10 valid ones
datamodule:
  num_workers: 0             # parallel trials use the cores better; the worker changes speed, not results
model:                       # one width for the whole network, searched as model.effect
  particle_hidden: ${model.effect}
  relation_hidden: ${model.effect}
hydra:
  callbacks:
    resume_study:
      _target_: dpi.search.ResumeStudy
  sweeper:
    storage: sqlite:///${paths.outputs_dir}/search/${env.name}.db
    study_name: ${env.name}
    direction: minimize
    n_trials: 20             # the study's size: a resumed search runs only the trials it lacks
    n_jobs: ${hydra.launcher.n_jobs}
    max_failure_rate: 0.5    # a trial that raises is recorded as failed; a batch that fails all its trials stops the search
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 0                # a resumed search adds the study's trial count (dpi.search.ResumeStudy)
      n_startup_trials: 8    # random trials before TPE models the objective
