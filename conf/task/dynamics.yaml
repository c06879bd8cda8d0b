# One-step training on normalised next velocities (tasks/dynamics.py); the paper's optimiser settings.
_target_: tasks.dynamics.DynamicsTask
_partial_: true              # dpi.train adds env, model and the train statistics
lr: 1.0e-4
lr_factor: 0.8               # ReduceLROnPlateau on valid/loss
lr_patience: 3
lr_schedule: plateau         # plateau (ReduceLROnPlateau above) | exponential: lr to lr * lr_final over the run's steps
lr_final: 0.01               # exponential: the last step's lr as a fraction of lr
velocity_noise: 0.0          # std (m/s) of random-walk input noise; folded into the velocity scale
rollouts_per_validation: 1   # open-loop valid rollouts per validation epoch (valid/rollout_mse)
pushforward: 0               # up to this many steps the model takes on its own before the state it trains on (pushforward trick)
pushforward_pull: 1.0        # a pushed sample's target: its drift from the truth taken back by this fraction (1: the true next frame, 0: the truth's step)
position_noise: 0.0          # std (m) of noise on the positions at t alone (velocities kept): the model learns to pull back
lr_warmup_steps: 0           # the rate ramps up linearly over this many optimiser steps
