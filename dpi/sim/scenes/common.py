"""What the scene scripts share: lattices of particles, the solver from the env, the frame loop."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from omegaconf import DictConfig

from dpi.errors import ConfigError
from dpi.sim.solver import Boxes, ShapeGroups, Solver, SolverParams


def lattice(dims, spacing: float, origin) -> np.ndarray:
    """Points of a dims[0] x dims[1] x dims[2] grid. Shapes: -> (prod(dims), 3)."""
    axes = [np.arange(int(d)) * spacing for d in dims]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3) + np.asarray(origin, float)


def solver_params(env: DictConfig, scale: float) -> SolverParams:
    """The env's `simulator` block as SolverParams; lengths shrink with the particle scale."""
    sim = env.simulator
    solid_mass = float(sim.get("solid_mass", 1.0))
    if not solid_mass > 0:
        raise ConfigError(
            f"env.simulator.solid_mass: expected a positive mass (relative to a fluid particle's), got {solid_mass}"
        )

    def length(key: str) -> float | None:
        return None if sim.get(key) is None else float(sim[key]) / scale

    return SolverParams(
        dt=float(env.dt),
        iterations=int(sim.iterations),
        spacing=float(sim.spacing) / scale,
        viscosity=float(sim.viscosity),
        friction=float(sim.friction),
        cohesion=float(sim.get("cohesion", 0.0)),
        damping=float(sim.get("damping", 0.0)),
        corr_k=float(sim.get("corr_k", 0.1)),
        fluid_spacing=length("fluid_spacing"),
        solid_mass=solid_mass,
        collision_margin=length("collision_margin"),
    )


def solver_for(env: DictConfig, fluid, body, groups: ShapeGroups | None, scale: float, backend: str) -> Solver:
    params = solver_params(env, scale)
    lower = [np.nan if f is None else float(f) for f in env.boundary.lower]
    upper = [np.nan if f is None else float(f) for f in env.boundary.upper]
    return Solver(params, fluid, body, groups, lower=lower, upper=upper, backend=backend)


def simulate(
    solver: Solver,
    x: np.ndarray,
    frames: int,
    warmup: int,
    boxes_at: Callable[[int], Boxes] = lambda t: Boxes.none(),
    record_rest: bool = False,
    v: np.ndarray | None = None,
    jumps: frozenset[int] = frozenset(),
):
    """Run `warmup` frames, then record `frames` frames (frame t's boxes from `boxes_at(t)`), starting
    from velocities `v` (zero when None). At a frame in `jumps` the boxes are put at their new pose
    before the step into it instead of sweeping there (a new grip starts).

    -> positions (T, N, 3) float32, rest (T, N, 3) float32 or None, and the velocity of frame 0,
    (p_0 - p_-1) / dt from the last warm-up frame (`v` without warm-up), (N, 3) float32.
    """
    v = np.zeros_like(x) if v is None else np.asarray(v, float)
    first = v
    previous = x
    for t in range(-warmup, 0):
        previous = x
        x, v = solver.step(x, v, boxes_at(t), boxes_at(t))
    first_velocity = ((x - previous) / solver.params.dt if warmup else first).astype(np.float32)
    positions = np.zeros((frames,) + x.shape, np.float32)
    rest = np.zeros_like(positions) if record_rest else None
    for t in range(frames):
        positions[t] = x
        if record_rest:
            rest[t] = solver.rest_positions(len(x)) if t else x
        if t + 1 < frames:
            x, v = solver.step(x, v, boxes_at(t + 1 if t + 1 in jumps else t), boxes_at(t + 1))
    return positions, rest, first_velocity


def uniform(rng: np.random.Generator, bounds) -> float:
    low, high = bounds
    return float(rng.uniform(low, high))
