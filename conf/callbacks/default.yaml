model_checkpoint:            # best.ckpt: the validation that scored best on `select_on`, its neighbours not diverged
  _target_: tasks.selection.StableCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  monitor: ${select_on}
  divergence: .inf           # only a neighbour that is not finite rules a validation out (docs/hard_cases.md); 10: also one 10x away
divergence_stop:             # a validation not finite or 1000x the best so far ends the run, saying so
  _target_: tasks.divergence.DivergenceStop
  monitor: ${select_on}
  factor: 1000.0
latest_checkpoint:           # last.ckpt: every validation's state, to resume from (ckpt_path=)
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  enable_version_counter: false
learning_rate_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
interrupted:                 # SIGTERM, Ctrl-C or an error: the state at that step, to resume from
  _target_: lightning.pytorch.callbacks.OnExceptionCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: interrupted
rollout_media:               # wandb / TensorBoard only: a rollout video and strip every few validations
  _target_: tasks.media.RolloutMedia
  dirpath: ${paths.output_dir}/media
  every_n_validations: 4
  frames: 60
  stride: 2
