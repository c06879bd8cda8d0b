# The default callbacks, and every validation's checkpoint kept as checkpoints/validations/step=<N>.ckpt,
# so that checkpoint rules can be compared afterwards (benchmarks/seed_spread.py). Training is unchanged.
defaults:
  - default

every_validation:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints/validations
  filename: "{step}"
  save_top_k: -1
  monitor: null
  mode: max                  # unused without a monitor; it makes this callback's state key unlike last.ckpt's
