_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
accelerator: cpu
devices: 1
max_epochs: 10
gradient_clip_val: 1.0
log_every_n_steps: 10
deterministic: false
