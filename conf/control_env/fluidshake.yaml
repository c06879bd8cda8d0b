# @package control
# FluidShake: the box's x velocity per step, for `window` frames from frame `start_frame` of a
# simulated rollout; MPC re-plans every `replan_every` frames.
methods: [random, rs, rs_to, rs_to_mpc]
window: 50
start_frame: 50
iterations: 10               # RMSprop steps per (re-)plan (the paper: 10)
replan_every: 10
