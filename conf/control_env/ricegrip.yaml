# @package control
# RiceGrip: `grips` consecutive grips (x, z, yaw, gap) of a fresh cuboid; MPC re-plans after every
# `replan_every` grips; rs_to_mpc_guess plans with the middle of the physical parameters' ranges
# throughout, rs_to_id starts there.
methods: [random, rs, rs_to, rs_to_mpc, rs_to_mpc_guess, rs_to_id]
grips: 3
iterations: 20               # RMSprop steps per (re-)plan (the paper: 20)
replan_every: 1
initial: null                # a mesh file (.obj, .ply, .stl) to start from instead of a random cuboid
fill: 768                    # ... filled with this many particles (the paper's real-world object: 768)
initial_size: 0.9            # ... scaled to this largest side in metres (the cuboids: 0.8 to 1.0)
