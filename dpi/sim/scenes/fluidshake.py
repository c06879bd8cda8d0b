"""FluidShake: a block of fluid in an open 5-wall box that moves along x with a random walk."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from dpi.io.rollouts import Rollout
from dpi.materials import Material
from dpi.sim.scenes.common import lattice, simulate, solver_for, uniform
from dpi.sim.scenes.geometry import shake_box_walls
from dpi.sim.solver import Boxes


def box_path(env: DictConfig, rng: np.random.Generator, x0: float, frames: int) -> np.ndarray:
    """The box's x per frame: v += U(noise) - spring * x each frame. Shapes: -> (frames,)."""
    r, dt = env.randomization, float(env.dt)
    xs, x, v = np.zeros(frames), x0, 0.0
    for t in range(frames):
        x += v * dt
        v += uniform(rng, r.shake_noise) - float(r.shake_spring) * x
        xs[t] = x
    return xs


def simulate_rollout(env: DictConfig, rng: np.random.Generator, scale: float, backend: str) -> Rollout:
    r, box = env.randomization, env.box
    spacing = float(r.spacing) / scale
    dims = [
        int(round(rng.integers(r.dim_x[0], r.dim_x[1] + 1) * scale)),
        int(round(rng.integers(r.dim_y[0], r.dim_y[1] + 1) * scale)),
        int(round(r.dim_z * scale)),
    ]
    centre_x = uniform(rng, r.centre_x)
    width = dims[0] * spacing + uniform(rng, r.extra_width)
    origin = [centre_x - (dims[0] - 1) / 2 * spacing, spacing / 2 + box.border + 0.01, -(dims[2] - 1) / 2 * spacing]
    x = lattice(dims, spacing, origin)
    half_extents, offsets = shake_box_walls(width, float(box.depth), float(box.height), float(box.border))
    frames = int(env.frames)
    path = box_path(env, rng, centre_x, frames)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))

    def boxes_at(t: int) -> Boxes:
        return Boxes(offsets + [path[max(t, 0)], 0.0, 0.0], quats, half_extents)

    solver = solver_for(env, np.ones(len(x), bool), np.zeros(len(x)), None, scale, backend)
    positions, _, _ = simulate(solver, x, frames, int(env.simulator.warmup_frames), boxes_at)
    return Rollout(
        positions=positions,
        material=np.full(len(x), Material.FLUID, np.int8),
        instance=np.zeros(len(x), np.int32),
        clusters=np.full(len(x), -1, np.int32),
        shape_positions=np.stack([boxes_at(t).centres for t in range(frames)]).astype(np.float32),
        shape_quats=np.tile(quats, (frames, 1, 1)).astype(np.float32),
        shape_half_extents=half_extents.astype(np.float32),
        attrs={
            "dim_x": dims[0],
            "dim_y": dims[1],
            "dim_z": dims[2],
            "box_width": width,
            "box_depth": float(box.depth),
            "centre_x": centre_x,
        },
    )


def shape_half_extents(env: DictConfig, params: dict[str, float], num_shapes: int) -> np.ndarray:
    """The 5 walls' half extents (5, 3) of a box `params["box_width"]` x `params["box_depth"]` (FleX's
    files store the box's size among their scene parameters, not the walls')."""
    half_extents, _ = shake_box_walls(params["box_width"], params["box_depth"], env.box.height, env.box.border)
    return half_extents
