"""RiceGrip: two box fingers close on an elasto-plastic cuboid and reopen; the dent stays."""

from __future__ import annotations

import math

import numpy as np
from omegaconf import DictConfig

from dpi.clustering import kmeans
from dpi.io.rollouts import Rollout
from dpi.materials import Material
from dpi.sim.scenes.common import lattice, simulate, solver_for, solver_params, uniform
from dpi.sim.solver import Boxes, ShapeGroups


def soft_clusters(x: np.ndarray, dims, spacing: float, every: int, radius: float) -> list[np.ndarray]:
    """Overlapping clusters: centres on every `every`-th lattice point, members within `radius` of them."""
    centres = lattice([math.ceil(d / every) for d in dims], spacing * every, x.min(0))
    clusters = []
    for centre in centres:
        members = np.nonzero(((x - centre) ** 2).sum(1) < radius**2)[0]
        if len(members) >= 4:
            clusters.append(members)
    return clusters


PLASTIC_PARAMS = ("cluster_stiffness", "cluster_plastic_threshold", "cluster_plastic_creep")


def add_plastic_clusters(
    groups: ShapeGroups, x: np.ndarray, members: np.ndarray, dims, spacing: float, sim: DictConfig, params: dict
) -> None:
    """The overlapping soft clusters of the plastic body x[members] (lattice `dims` at `spacing`), with
    the cluster parameters `params` (cluster_stiffness, cluster_plastic_threshold, cluster_plastic_creep)."""
    for cluster in soft_clusters(
        x[members], dims, spacing, int(sim.cluster_spacing), float(sim.cluster_radius) * spacing
    ):
        groups.add(
            members[cluster],
            x,
            float(params["cluster_stiffness"]),
            rigid=False,
            threshold=float(params["cluster_plastic_threshold"]),
            creep=float(params["cluster_plastic_creep"]),
        )


def finger_poses(env: DictConfig, offset: float, angle: float, gap: float, frames: int):
    """Finger centres (T, 2, 3) and quats (2, 4): placed across the grip point, closing to `gap` as
    sin(rate t) rises, reopening as it falls."""
    f = env.finger
    x, z = offset * math.cos(angle), offset * math.sin(angle)
    distance = max(math.hypot(x, z), 1e-6)
    across = np.array([z, -x]) / distance  # from the grip point to finger 0
    half = float(f.rest_distance) / 2
    travel = (float(f.rest_distance) - gap) / 2
    yaw = math.atan2(x, z) if abs(z) > 1e-9 else math.pi / 2
    quat = np.array([0.0, math.sin(yaw / 2), 0.0, math.cos(yaw / 2)])
    centres = np.zeros((frames, 2, 3))
    for t in range(frames):
        closing = math.sin(float(env.randomization.grip_rate) * max(t, 0) * float(env.dt)) * travel
        for k, sign in enumerate((1.0, -1.0)):
            planar = np.array([x, z]) + sign * across * (half - closing)
            centres[t, k] = [planar[0], float(f.height), planar[1]]
    return centres, np.tile(quat, (2, 1))


def simulate_rollout(env: DictConfig, rng: np.random.Generator, scale: float, backend: str) -> Rollout:
    r, sim = env.randomization, env.simulator
    spacing = float(sim.spacing) / scale
    dims = [int(round(rng.integers(r.dims[0], r.dims[1] + 1) * scale)) for _ in range(3)]
    floor = solver_params(env, scale).margin  # the cuboid rests on the floor from frame 0
    x = lattice(dims, spacing, [-(dims[0] - 1) * spacing / 2, floor, -(dims[2] - 1) * spacing / 2])
    params = {name: uniform(rng, r[name]) for name in PLASTIC_PARAMS}
    x += rng.uniform(-1.0, 1.0, x.shape) * float(r.get("jitter", 0.0)) * spacing
    x[:, 1] = np.maximum(x[:, 1], floor)
    groups = ShapeGroups()
    add_plastic_clusters(groups, x, np.arange(len(x)), dims, spacing, sim, params)
    # Consecutive grips of one object (the release grips each three times): each grip its own pose.
    frames, grips = int(env.frames), int(r.get("grips_per_object", 1))
    offsets, angles, gaps, centres, quats = [], [], [], [], []
    for _ in range(grips):
        offset, angle, gap = uniform(rng, r.grip_offset), uniform(rng, (0.0, 2 * math.pi)), uniform(rng, r.grip_gap)
        grip_centres, grip_quats = finger_poses(env, offset, angle, gap, frames)
        offsets.append(offset), angles.append(angle), gaps.append(gap)
        centres.append(grip_centres), quats.append(np.tile(grip_quats, (frames, 1, 1)))
    centres, quats = np.concatenate(centres), np.concatenate(quats)  # (grips * frames, 2, 3 | 4)
    half_extents = shape_half_extents(env, {}, 2)

    def boxes_at(t: int) -> Boxes:
        return Boxes(centres[max(t, 0)], quats[max(t, 0)], half_extents)

    solver = solver_for(env, np.zeros(len(x), bool), np.zeros(len(x)), groups, scale, backend)
    positions, rest, _ = simulate(
        solver,
        x,
        grips * frames,
        int(sim.warmup_frames),
        boxes_at,
        record_rest=True,
        jumps=frozenset(range(frames, grips * frames, frames)),
    )
    clusters = kmeans(positions[0], int(env.roots)).astype(np.int32)
    return Rollout(
        positions=positions,
        rest_positions=rest,
        material=np.full(len(x), Material.PLASTIC, np.int8),
        instance=np.zeros(len(x), np.int32),
        clusters=clusters,
        shape_positions=centres.astype(np.float32),
        shape_quats=quats.astype(np.float32),
        shape_half_extents=half_extents.astype(np.float32),
        attrs={
            **params,
            "dim_x": dims[0],
            "dim_y": dims[1],
            "dim_z": dims[2],
            **_per_grip("grip_offset", offsets),
            **_per_grip("grip_angle", angles),
            **_per_grip("grip_gap", gaps),
        },
    )


def _per_grip(name: str, values: list[float]) -> dict:
    """One grip's value as a number (as before consecutive grips), several grips' as an array."""
    return {name: values[0] if len(values) == 1 else np.asarray(values)}


def shape_half_extents(env: DictConfig, params: dict[str, float], num_shapes: int) -> np.ndarray:
    """Every finger's half extents (num_shapes, 3): all fingers are the same box."""
    return np.tile(np.asarray(env.finger.half_extents, dtype=np.float64), (num_shapes, 1))
