"""RiceGrip: two box fingers close on an elasto-plastic cuboid and reopen; the dent stays."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from omegaconf import DictConfig

from dpi.clustering import kmeans
from dpi.io.rollouts import Rollout
from dpi.materials import Material
from dpi.sim.scenes.common import lattice, simulate, solver_for, solver_params, uniform
from dpi.sim.solver import Boxes, ShapeGroups, Solver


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
# FleX's range of the plastic threshold (the release's scene_params). The env fixes it, since every grip
# strains the clusters far past it (docs/simulator.md); benchmarks/identifiability.py still sweeps it.
FLEX_THRESHOLD_RANGE = {"cluster_plastic_threshold": (1.0e-5, 5.0e-4)}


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


GRIP_FIELDS = ("x", "z", "yaw", "gap")  # a grip: its point in the horizontal plane, the fingers' yaw, their closest gap


def sample_grip(env: DictConfig, rng: np.random.Generator) -> np.ndarray:
    """A random grip (the generator's, and control's sampler): a point at a uniform angle within
    `grip_offset` of the origin, fingers closing across the line to it. Shapes: -> (4,) GRIP_FIELDS."""
    r = env.randomization
    offset, angle, gap = uniform(rng, r.grip_offset), uniform(rng, (0.0, 2 * math.pi)), uniform(rng, r.grip_gap)
    x, z = offset * math.cos(angle), offset * math.sin(angle)
    return np.array([x, z, math.atan2(x, z) if abs(z) > 1e-9 else math.pi / 2, gap])


def finger_path(env: DictConfig, grips: torch.Tensor, frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Finger centres and quats over consecutive grips, `frames` frames each: the fingers start
    `rest_distance` apart across the grip point, close to `gap` as sin(rate t) rises and reopen as it
    falls. Differentiable in the grips.

    Shapes: grips (..., G, 4) GRIP_FIELDS -> centres (..., G * frames, 2, 3), quats (..., G * frames, 2, 4).
    """
    f = env.finger
    x, z, yaw, gap = grips.unbind(-1)  # (..., G) each
    t = torch.arange(frames, dtype=grips.dtype)
    rise = torch.sin(float(env.randomization.grip_rate) * t * float(env.dt))  # (F,)
    half = float(f.rest_distance) / 2 - rise * ((float(f.rest_distance) - gap[..., None]) / 2)  # (..., G, F)
    sign = torch.tensor([1.0, -1.0], dtype=grips.dtype)  # finger 0 on the +across side
    across_x, across_z = torch.cos(yaw)[..., None, None], -torch.sin(yaw)[..., None, None]
    reach = half[..., None] * sign  # (..., G, F, 2)
    centres = torch.stack(
        [
            x[..., None, None] + across_x * reach,
            torch.full_like(reach, float(f.height)),
            z[..., None, None] + across_z * reach,
        ],
        -1,
    )
    zero = torch.zeros_like(yaw)
    quat = torch.stack([zero, torch.sin(yaw / 2), zero, torch.cos(yaw / 2)], -1)  # (..., G, 4)
    quats = quat[..., None, None, :].expand(*reach.shape, 4)
    return centres.flatten(-4, -3), quats.flatten(-4, -3)


@dataclass
class GripSetup:
    """A RiceGrip cuboid before any grip: its particles, lattice and physical parameters."""

    x: np.ndarray  # (N, 3)
    dims: list[int]
    spacing: float
    params: dict[str, float]  # PLASTIC_PARAMS


def set_up(env: DictConfig, rng: np.random.Generator, scale: float) -> GripSetup:
    r, sim = env.randomization, env.simulator
    spacing = float(sim.spacing) / scale
    dims = [int(round(rng.integers(r.dims[0], r.dims[1] + 1) * scale)) for _ in range(3)]
    floor = solver_params(env, scale).margin  # the cuboid rests on the floor from frame 0
    x = lattice(dims, spacing, [-(dims[0] - 1) * spacing / 2, floor, -(dims[2] - 1) * spacing / 2])
    params = {name: uniform(rng, r[name]) for name in PLASTIC_PARAMS}
    x += rng.uniform(-1.0, 1.0, x.shape) * float(r.get("jitter", 0.0)) * spacing
    x[:, 1] = np.maximum(x[:, 1], floor)
    return GripSetup(x, dims, spacing, params)


def set_up_object(env: DictConfig, rng: np.random.Generator, x: np.ndarray) -> GripSetup:
    """A RiceGrip set-up of a given object (its particles, e.g. a filled mesh: dpi.sim.mesh) instead of
    a cuboid: clusters as over a lattice covering it, random physical parameters."""
    r, spacing = env.randomization, float(env.simulator.spacing)
    dims = [int(np.ceil(extent / spacing)) + 1 for extent in x.max(0) - x.min(0)]
    return GripSetup(np.asarray(x, np.float64), dims, spacing, {name: uniform(rng, r[name]) for name in PLASTIC_PARAMS})


def solver(env: DictConfig, setup: GripSetup, scale: float, backend: str) -> Solver:
    """The solver with the cuboid's soft clusters (its plastic state lives in the solver)."""
    groups = ShapeGroups()
    add_plastic_clusters(
        groups, setup.x, np.arange(len(setup.x)), setup.dims, setup.spacing, env.simulator, setup.params
    )
    return solver_for(env, np.zeros(len(setup.x), bool), np.zeros(len(setup.x)), groups, scale, backend)


def finger_boxes(env: DictConfig, centres: np.ndarray, quats: np.ndarray) -> Boxes:
    """The fingers at one frame. Shapes: centres (2, 3), quats (2, 4)."""
    return Boxes(centres, quats, shape_half_extents(env, {}, 2))


def simulate_rollout(env: DictConfig, rng: np.random.Generator, scale: float, backend: str) -> Rollout:
    setup = set_up(env, rng, scale)
    # Consecutive grips of one object (the release grips each three times): each grip its own pose.
    frames, count = int(env.frames), int(env.randomization.get("grips_per_object", 1))
    grips = np.stack([sample_grip(env, rng) for _ in range(count)])  # (G, 4)
    centres, quats = (a.numpy() for a in finger_path(env, torch.from_numpy(grips), frames))

    def boxes_at(t: int) -> Boxes:
        return finger_boxes(env, centres[max(t, 0)], quats[max(t, 0)])

    positions, rest, _ = simulate(
        solver(env, setup, scale, backend),
        setup.x,
        count * frames,
        int(env.simulator.warmup_frames),
        boxes_at,
        record_rest=True,
        jumps=frozenset(range(frames, count * frames, frames)),
    )
    clusters = kmeans(positions[0], int(env.roots)).astype(np.int32)
    dims = setup.dims
    return Rollout(
        positions=positions,
        rest_positions=rest,
        material=np.full(len(setup.x), Material.PLASTIC, np.int8),
        instance=np.zeros(len(setup.x), np.int32),
        clusters=clusters,
        shape_positions=centres.astype(np.float32),
        shape_quats=quats.astype(np.float32),
        shape_half_extents=shape_half_extents(env, {}, 2).astype(np.float32),
        attrs={
            **setup.params,
            "dim_x": dims[0],
            "dim_y": dims[1],
            "dim_z": dims[2],
            **_per_grip("grip_offset", list(np.hypot(grips[:, 0], grips[:, 1]))),
            **_per_grip("grip_angle", list(np.arctan2(grips[:, 1], grips[:, 0]) % (2 * math.pi))),
            **_per_grip("grip_gap", list(grips[:, 3])),
        },
    )


def _per_grip(name: str, values: list[float]) -> dict:
    """One grip's value as a number (as before consecutive grips), several grips' as an array."""
    return {name: values[0] if len(values) == 1 else np.asarray(values)}


def shape_half_extents(env: DictConfig, params: dict[str, float], num_shapes: int) -> np.ndarray:
    """Every finger's half extents (num_shapes, 3): all fingers are the same box."""
    return np.tile(np.asarray(env.finger.half_extents, dtype=np.float64), (num_shapes, 1))
