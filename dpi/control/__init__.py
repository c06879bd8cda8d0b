"""Control with the learned model (`python -m dpi.control`): plan a kinematic shape's motion so that the
particles end close to a target, judged by running the plan in the ground-truth simulator.

`scenes` maps a few control numbers to shape motion per env and runs episodes in the simulator;
`plan_rollout` rolls the learned model out over candidate plans, batched and differentiable; `methods`
holds random shooting, trajectory optimisation, MPC and online system identification.
"""
