"""FluidShake: a block of fluid in an open 5-wall box that moves along x with a random walk.

The box's motion is one x velocity per step: `box_velocities` samples it (the generator's random walk,
also control's sampler) and `box_path` integrates it, differentiably, so a planner can move the box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from omegaconf import DictConfig

from dpi.io.rollouts import Rollout
from dpi.materials import Material
from dpi.sim.scenes.common import lattice, simulate, solver_for, uniform
from dpi.sim.scenes.geometry import shake_box_walls
from dpi.sim.solver import Boxes, Solver

WALL_QUATS = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))


@dataclass
class ShakeSetup:
    """A FluidShake scene before anything moves. Shapes: N particles, 5 walls."""

    x: np.ndarray  # (N, 3) the fluid block
    centre_x: float  # the box's x at frame 0
    half_extents: np.ndarray  # (5, 3)
    offsets: np.ndarray  # (5, 3) wall centres relative to the box's x
    attrs: dict

    def walls(self, box_x: float) -> Boxes:
        """The walls with the box at `box_x`."""
        return Boxes(self.offsets + [box_x, 0.0, 0.0], WALL_QUATS, self.half_extents)

    def wall_positions(self, box_x: torch.Tensor) -> torch.Tensor:
        """Wall centres of box positions. Shapes: box_x (...) -> (..., 5, 3)."""
        offsets = torch.as_tensor(self.offsets, dtype=box_x.dtype)
        shift = torch.stack([box_x, torch.zeros_like(box_x), torch.zeros_like(box_x)], -1)
        return offsets + shift[..., None, :]


def set_up(env: DictConfig, rng: np.random.Generator, scale: float) -> ShakeSetup:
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
    half_extents, offsets = shake_box_walls(width, float(box.depth), float(box.height), float(box.border))
    attrs = {
        "dim_x": dims[0],
        "dim_y": dims[1],
        "dim_z": dims[2],
        "box_width": width,
        "box_depth": float(box.depth),
        "centre_x": centre_x,
    }
    return ShakeSetup(lattice(dims, spacing, origin), centre_x, half_extents, offsets, attrs)


def solver(env: DictConfig, setup: ShakeSetup, scale: float, backend: str) -> Solver:
    return solver_for(env, np.ones(len(setup.x), bool), np.zeros(len(setup.x)), None, scale, backend)


def box_velocities(env: DictConfig, rng: np.random.Generator, x0: float, steps: int, v0: float = 0.0) -> np.ndarray:
    """The box's x velocity over each of `steps` steps from x0: v += U(noise) - spring * x before each
    step. Shapes: -> (steps,)."""
    r, dt = env.randomization, float(env.dt)
    velocities, x, v = np.zeros(steps), x0, v0
    for t in range(steps):
        v += uniform(rng, r.shake_noise) - float(r.shake_spring) * x
        velocities[t] = v
        x += v * dt
    return velocities


def box_path(x0: torch.Tensor, velocities: torch.Tensor, dt: float) -> torch.Tensor:
    """The box's x at each frame, from x0 and one velocity per step; differentiable.

    Shapes: x0 (...), velocities (..., T) -> (..., T + 1)."""
    return torch.cumsum(torch.cat([x0[..., None], velocities * dt], -1), -1)


def simulate_rollout(env: DictConfig, rng: np.random.Generator, scale: float, backend: str) -> Rollout:
    setup = set_up(env, rng, scale)
    frames = int(env.frames)
    velocities = box_velocities(env, rng, setup.centre_x, frames - 1)
    path = box_path(torch.tensor(setup.centre_x, dtype=torch.float64), torch.from_numpy(velocities), float(env.dt))
    path = path.numpy()

    def boxes_at(t: int) -> Boxes:
        return setup.walls(path[max(t, 0)])

    x = setup.x
    positions, _, _ = simulate(
        solver(env, setup, scale, backend), x, frames, int(env.simulator.warmup_frames), boxes_at
    )
    return Rollout(
        positions=positions,
        material=np.full(len(x), Material.FLUID, np.int8),
        instance=np.zeros(len(x), np.int32),
        clusters=np.full(len(x), -1, np.int32),
        shape_positions=np.stack([boxes_at(t).centres for t in range(frames)]).astype(np.float32),
        shape_quats=np.tile(WALL_QUATS, (frames, 1, 1)).astype(np.float32),
        shape_half_extents=setup.half_extents.astype(np.float32),
        attrs=setup.attrs,
    )


def shape_half_extents(env: DictConfig, params: dict[str, float], num_shapes: int) -> np.ndarray:
    """The 5 walls' half extents (5, 3) of a box `params["box_width"]` x `params["box_depth"]` (FleX's
    files store the box's size among their scene parameters, not the walls')."""
    half_extents, _ = shake_box_walls(params["box_width"], params["box_depth"], env.box.height, env.box.border)
    return half_extents
