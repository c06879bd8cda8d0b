"""BoxBath: a block of fluid flushes a rigid cube, placed at random, inside a walled bath."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from dpi.clustering import kmeans
from dpi.io.rollouts import Rollout
from dpi.materials import Material
from dpi.sim.scenes.common import lattice, simulate, solver_for, solver_params, uniform
from dpi.sim.solver import ShapeGroups


def simulate_rollout(env: DictConfig, rng: np.random.Generator, scale: float, backend: str) -> Rollout:
    r = env.randomization
    spacing = float(r.cube.spacing) / scale
    side = int(round(r.cube.side * scale))
    # the fluid block fills the bath's lower corner and the cube stands on the floor, as in FleX's frame 0
    corner = np.asarray(env.boundary.lower, float) + solver_params(env, scale).margin
    centre = np.array(
        [uniform(rng, r.cube.centre_x), corner[1] + spacing * (side - 1) / 2, uniform(rng, r.cube.centre_z)]
    )
    cube = lattice((side,) * 3, spacing, centre - spacing * (side - 1) / 2)
    block = [int(round(b * scale)) for b in r.fluid.block]
    fluid = lattice(block, float(r.fluid.spacing) / scale, corner)
    x = np.concatenate([cube, fluid])
    n_cube = len(cube)
    groups = ShapeGroups()
    groups.add(np.arange(n_cube), x, 1.0, rigid=True)
    is_fluid = np.r_[np.zeros(n_cube, bool), np.ones(len(fluid), bool)]
    solver = solver_for(env, is_fluid, is_fluid.astype(int), groups, scale, backend)
    positions, _, _ = simulate(solver, x, int(env.frames), int(env.simulator.warmup_frames))
    clusters = np.full(len(x), -1, np.int32)
    clusters[:n_cube] = kmeans(positions[0, :n_cube], int(env.roots))
    return Rollout(
        positions=positions,
        material=np.r_[np.full(n_cube, Material.RIGID, np.int8), np.full(len(fluid), Material.FLUID, np.int8)],
        instance=is_fluid.astype(np.int32),
        clusters=clusters,
        attrs={"cube_x": float(centre[0]), "cube_z": float(centre[2])},
    )
