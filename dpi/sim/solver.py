"""A unified position-based dynamics solver in the manner of FleX (Macklin et al. 2014).

One frame is `substeps` substeps. Each substep: gravity and damping, prediction, one neighbour search, then
`iterations` rounds of constraints (fluid density, whose pressure also pushes solids: buoyancy;
contacts between bodies, shape matching, the container's faces and kinematic boxes), an exact
projection of rigid bodies (kept inside the faces), velocities from the positions' change, XSPH
viscosity, and volume-keeping plastic creep of soft clusters. The kernels come from
`kernels` (Numba) or `reference` (NumPy), which agree to rounding.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from dpi.sim import kernels, reference

BACKENDS = {"numba": kernels, "numpy": reference}


@dataclass
class SolverParams:
    """Lengths in metres, time in seconds."""

    dt: float = 1.0 / 60.0  # one frame
    substeps: int = 2
    iterations: int = 4
    gravity: float = -9.8
    damping: float = 0.0  # 1/s: velocities decay as exp(-damping t) (FleX's damping; drag on the drops)
    spacing: float = 0.05  # particle rest distance: contacts between bodies, faces, boxes
    fluid_spacing: float | None = None  # the fluid's rest distance (density), when not `spacing`
    kernel_scale: float = 2.0  # fluid kernel radius / fluid rest distance
    relaxation: float = 0.1  # PBF epsilon, relative to the rest gradient norm
    corr_k: float = 0.1  # artificial pressure, relative to the multipliers' scale
    corr_dq: float = 0.2  # ... at this fraction of the kernel radius
    viscosity: float = 0.01  # XSPH
    cohesion: float = 0.0  # share of the density constraint that pulls (under-dense) particles together
    friction: float = 0.1  # at faces and boxes, per iteration
    max_speed: float = 10.0  # velocities are clamped here (m/s): no blow-up in any range
    collision_margin: float | None = None  # particles keep this far from faces and boxes (default spacing / 2)
    solid_mass: float = 1.0  # a solid particle's mass relative to a fluid particle's (contacts, pressure)

    @property
    def margin(self) -> float:
        return self.spacing / 2 if self.collision_margin is None else self.collision_margin

    @property
    def fluid_rest(self) -> float:
        return self.fluid_spacing or self.spacing

    @property
    def kernel_radius(self) -> float:
        return self.kernel_scale * self.fluid_rest


@dataclass
class ShapeGroups:
    """Shape-matching groups (a rigid body, or the overlapping clusters of a soft body).

    CSR members: start (G + 1,), index (M,), rest (M, 3) offsets from the group's rest centre;
    per group: stiffness (G,), rigid (G,) bool, plastic threshold and creep (G,).
    """

    start: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    rest: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    stiffness: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rigid: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    threshold: np.ndarray = field(default_factory=lambda: np.zeros(0))
    creep: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def count(self) -> int:
        return len(self.start) - 1

    def add(
        self,
        members: np.ndarray,
        positions: np.ndarray,
        stiffness: float,
        rigid: bool,
        threshold: float = 0.0,
        creep: float = 0.0,
    ) -> None:
        rest = positions[members] - positions[members].mean(0)
        self.start = np.append(self.start, self.start[-1] + len(members))
        self.index = np.concatenate([self.index, members]).astype(np.int64)
        self.rest = np.concatenate([self.rest, rest])
        self.stiffness = np.append(self.stiffness, stiffness)
        self.rigid = np.append(self.rigid, rigid)
        self.threshold = np.append(self.threshold, threshold)
        self.creep = np.append(self.creep, creep)


@dataclass
class Boxes:
    """Kinematic oriented boxes at one instant: centres (S, 3), quats (S, 4) x y z w, half extents (S, 3)."""

    centres: np.ndarray
    quats: np.ndarray
    half_extents: np.ndarray

    @classmethod
    def none(cls) -> Boxes:
        return cls(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3)))


def quat_matrices(quats: np.ndarray) -> np.ndarray:
    """(S, 4) x y z w -> (S, 3, 3)."""
    q = quats / np.linalg.norm(quats, axis=1, keepdims=True).clip(1e-12)
    x, y, z, w = q.T
    return np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        1,
    ).reshape(-1, 3, 3)


def lattice_sums(spacing: float, h: float) -> tuple[float, float]:
    """Density (self included) and sum of |grad C|^2 (with rho0 = 1) at an interior lattice particle."""
    reach = int(math.ceil(h / spacing))
    offsets = np.arange(-reach, reach + 1) * spacing
    points = np.stack(np.meshgrid(offsets, offsets, offsets, indexing="ij"), -1).reshape(-1, 3)
    r2 = (points**2).sum(1)
    rho = reference.poly6(r2, h).sum()
    r = np.sqrt(r2)
    grads = reference.spiky_scale(r, h)[:, None] * points
    return float(rho), float((grads**2).sum() + (grads.sum(0) ** 2).sum())


class Solver:
    """Steps particles: fluid (`fluid`), bodies (`body`: particles of one object share a body id; a
    fluid is one body), shape-matching `groups`, the container faces `lower`/`upper` (nan = open)."""

    def __init__(
        self,
        params: SolverParams,
        fluid: np.ndarray,
        body: np.ndarray,
        groups: ShapeGroups | None = None,
        lower=(math.nan,) * 3,
        upper=(math.nan,) * 3,
        backend: str = "numba",
    ):
        self.params = params
        self.k = BACKENDS[backend]
        self.fluid = np.asarray(fluid, bool)
        self.body = np.asarray(body, np.int64)
        self.inv_mass = np.where(self.fluid, 1.0, 1.0 / params.solid_mass)
        self.groups = groups or ShapeGroups()
        self.lower = np.asarray(lower, float)
        self.upper = np.asarray(upper, float)
        rho, grad2 = lattice_sums(params.fluid_rest, params.kernel_radius)
        self.rho0 = rho
        self.epsilon = params.relaxation * grad2 / rho**2
        # s_corr enters beside the multipliers: give it their scale (1 / sum |grad C|^2 at rest)
        self.corr_k = params.corr_k * rho**2 / grad2
        self.goals = np.zeros((len(self.groups.index), 3))
        self.group_quats = np.tile([0.0, 0.0, 0.0, 1.0], (self.groups.count, 1))  # rest shapes start unrotated
        # pairs are needed for the fluid's kernel, or for contacts between bodies; one solid needs none
        self.any_fluid = bool(self.fluid.any())
        self.any_contacts = len(np.unique(self.body)) > 1  # within a body (a fluid is one) nothing collides
        self.search_radius = (
            max(params.kernel_radius, params.spacing)
            if self.any_fluid
            else params.spacing
            if self.any_contacts
            else None
        )

    def __deepcopy__(self, memo: dict) -> Solver:
        """A branch of this simulation: its own state (rest shapes, goals), the same kernels."""
        clone = copy.copy(self)
        for name, value in vars(self).items():
            if name != "k":
                setattr(clone, name, copy.deepcopy(value, memo))
        return clone

    def step(self, x: np.ndarray, v: np.ndarray, boxes_from: Boxes, boxes_to: Boxes) -> tuple[np.ndarray, np.ndarray]:
        """One frame. Shapes: x, v (N, 3) -> (N, 3), (N, 3); boxes move linearly from `boxes_from` to `boxes_to`."""
        p_ = self.params
        for sub in range(p_.substeps):
            start_f, end_f = sub / p_.substeps, (sub + 1) / p_.substeps
            x, v = self.substep(x, v, _between(boxes_from, boxes_to, start_f), _between(boxes_from, boxes_to, end_f))
        return x, v

    def substep(
        self, x: np.ndarray, v: np.ndarray, boxes_from: Boxes, boxes_to: Boxes
    ) -> tuple[np.ndarray, np.ndarray]:
        p_, k, g = self.params, self.k, self.groups
        dt = p_.dt / p_.substeps
        h = p_.kernel_radius
        v = v.copy()
        v[:, 1] += p_.gravity * dt
        if p_.damping > 0:
            v *= math.exp(-p_.damping * dt)
        p = x + v * dt
        if self.search_radius is None:
            start, index = np.zeros(len(p) + 1, np.int64), np.zeros(0, np.int64)
        else:
            start, index = k.neighbors(p, self.search_radius)
        rotations = quat_matrices(boxes_to.quats) if len(boxes_to.quats) else np.zeros((0, 3, 3))
        motion = boxes_to.centres - boxes_from.centres
        if self.any_contacts:
            contact_start, contact_index = k.contact_candidates(start, index, self.fluid, self.body)
        for _ in range(p_.iterations):  # p is this substep's own array: corrections apply in place
            if self.any_fluid:
                p += k.density_delta(
                    p,
                    start,
                    index,
                    self.fluid,
                    self.inv_mass,
                    h,
                    self.rho0,
                    self.epsilon,
                    p_.cohesion,
                    self.corr_k,
                    p_.corr_dq,
                )
            if self.any_contacts:
                contact, count = k.contact_delta(
                    p, contact_start, contact_index, self.fluid, self.body, self.inv_mass, p_.spacing
                )
                p += contact / np.maximum(count, 1.0)[:, None]
            if g.count:
                match, count, _, _ = k.shape_match(p, g.start, g.index, g.rest, g.stiffness, self.group_quats)
                p += match / np.maximum(count, 1.0)[:, None]
            p = k.collide(
                p,
                x,
                self.lower,
                self.upper,
                boxes_to.centres,
                rotations,
                boxes_to.half_extents,
                motion,
                p_.margin,
                p_.friction,
            )
        if g.count:
            p = self._finish_groups(p)
        v = (p - x) / dt
        if self.any_fluid and p_.viscosity > 0:
            v = k.xsph(v, p, start, index, self.fluid, h, p_.viscosity)
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        v = v * np.minimum(1.0, p_.max_speed / np.maximum(speed, 1e-12))
        return p, v

    def _finish_groups(self, p: np.ndarray) -> np.ndarray:
        """Rigid groups land exactly on their goals, moved back inside the container's faces as a whole;
        plastic clusters creep towards their current shape."""
        g = self.groups
        _, _, goals, rotations = self.k.shape_match(p, g.start, g.index, g.rest, g.stiffness, self.group_quats)
        self.goals = goals
        for group in np.nonzero(g.rigid)[0]:
            members = slice(g.start[group], g.start[group + 1])
            goals[members] += self._back_inside(goals[members])
            p[g.index[members]] = goals[members]
        self.k.plastic_creep(p, g.start, g.index, g.rest, rotations, g.threshold, g.creep)
        return p

    def _back_inside(self, body: np.ndarray) -> np.ndarray:
        """The translation that takes a rigid body's particles (M, 3) out of the faces (enlarged by the
        margin): a light body pressed into a wall by the fluid would otherwise land beyond it. -> (3,)"""
        margin = self.params.margin
        low = np.nan_to_num(self.lower + margin - body.min(0), nan=0.0).clip(0.0)
        high = np.nan_to_num(self.upper - margin - body.max(0), nan=0.0).clip(None, 0.0)
        return low + high

    def rest_positions(self, count: int) -> np.ndarray:
        """Per particle, the mean of its groups' goal positions (FleX's shape-matching goals). (N, 3)."""
        g = self.groups
        total = np.zeros((count, 3))
        hits = np.zeros(count)
        np.add.at(total, g.index, self.goals)
        np.add.at(hits, g.index, 1.0)
        return total / np.maximum(hits, 1.0)[:, None]


def _between(a: Boxes, b: Boxes, f: float) -> Boxes:
    if not len(a.centres):
        return a
    quats = (1 - f) * a.quats + f * b.quats
    return Boxes(
        a.centres + f * (b.centres - a.centres), quats / np.linalg.norm(quats, axis=1, keepdims=True), a.half_extents
    )
