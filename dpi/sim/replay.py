"""Replays of recorded rollouts: our solver from another simulator's first frame, under its recorded shapes.

The scenes draw their scenario at random (drop positions, cube placement, the box's random walk, the
grip), so two simulators compared on fresh draws differ by the draws as much as by the physics. A
replay runs the same scenario: the recorded frame 0 (and its velocities, where stored), the recorded
kinematic boxes frame by frame, the recorded plastic parameters; bodies and clusters are made the way
the scene scripts make them.
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from dpi.errors import UserError
from dpi.io.rollouts import Rollout
from dpi.materials import Material
from dpi.sim.scenes.common import simulate, solver_for
from dpi.sim.scenes.ricegrip import PLASTIC_PARAMS, add_plastic_clusters
from dpi.sim.solver import Boxes, ShapeGroups


def shape_groups(
    env: DictConfig, x: np.ndarray, material: np.ndarray, instance: np.ndarray, attrs: dict
) -> ShapeGroups:
    """A rigid group per rigid object; overlapping plastic clusters (the RiceGrip rule) per plastic one."""
    groups = ShapeGroups()
    for obj in np.unique(instance):
        members = np.nonzero(instance == obj)[0]
        kind = int(material[members[0]])
        if kind == Material.RIGID:
            groups.add(members, x, 1.0, rigid=True)
        elif kind == Material.PLASTIC:
            missing = [name for name in PLASTIC_PARAMS if name not in attrs]
            if missing:
                raise UserError(f"replay: a plastic object needs the rollout attributes {', '.join(missing)}")
            spacing = float(env.simulator.spacing)
            extent = x[members].max(0) - x[members].min(0)
            dims = np.ceil(extent / spacing).astype(int) + 1
            add_plastic_clusters(groups, x, members, dims, spacing, env.simulator, attrs)
    return groups


def replay(env: DictConfig, recorded: Rollout, backend: str = "numba") -> Rollout:
    """Our simulation of `recorded`'s scenario, as a Rollout of the same frames, particles and shapes."""
    x = recorded.positions[0].astype(np.float64)
    fluid = recorded.material == Material.FLUID
    groups = shape_groups(env, x, recorded.material, recorded.instance, recorded.attrs)
    solver = solver_for(env, fluid, recorded.instance.astype(np.int64), groups, 1.0, backend)
    v = None if recorded.velocities is None else recorded.velocities[0]

    def boxes_at(t: int) -> Boxes:
        if not recorded.num_shapes:
            return Boxes.none()
        return Boxes(
            recorded.shape_positions[t].astype(np.float64),
            recorded.shape_quats[t].astype(np.float64),
            recorded.shape_half_extents.astype(np.float64),
        )

    plastic = bool((recorded.material == Material.PLASTIC).any())
    positions, rest, _ = simulate(solver, x, recorded.num_frames, 0, boxes_at, record_rest=plastic, v=v)
    return Rollout(
        positions=positions,
        rest_positions=rest,
        material=recorded.material,
        instance=recorded.instance,
        clusters=recorded.clusters,
        shape_positions=recorded.shape_positions,
        shape_quats=recorded.shape_quats,
        shape_half_extents=recorded.shape_half_extents,
        attrs=dict(recorded.attrs),
    )
