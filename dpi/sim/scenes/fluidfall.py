"""FluidFall: two viscous drops (4^3 and 5^3 particles) fall, collide and merge."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from dpi.io.rollouts import Rollout, derive_velocities
from dpi.materials import Material
from dpi.sim.scenes.common import lattice, simulate, solver_for, uniform


def simulate_rollout(env: DictConfig, rng: np.random.Generator, scale: float, backend: str) -> Rollout:
    r = env.randomization
    spacing = float(r.spacing) / scale
    drops = []
    heights = rng.permutation([uniform(rng, r.heights.low), uniform(rng, r.heights.high)])
    for name, height in zip(("small_drop", "large_drop"), heights):
        side = int(round(r[name].cube * scale))
        centre = rng.uniform(r[name].centre_low, r[name].centre_high)
        centre[1] = height
        drops.append(lattice((side,) * 3, spacing, centre - (side - 1) * spacing / 2))
    x = np.concatenate(drops)
    instance = np.concatenate([np.full(len(d), k, np.int32) for k, d in enumerate(drops)])
    solver = solver_for(env, np.ones(len(x), bool), np.zeros(len(x)), None, scale, backend)
    positions, _, first_velocity = simulate(solver, x, int(env.frames), int(env.simulator.warmup_frames))
    velocities = derive_velocities(positions, float(env.dt))
    velocities[0] = first_velocity
    return Rollout(
        positions=positions,
        material=np.full(len(x), Material.FLUID, np.int8),
        instance=instance,
        clusters=np.full(len(x), -1, np.int32),
        velocities=velocities,
        attrs={"centre_small": drops[0].mean(0), "centre_large": drops[1].mean(0)},
    )
