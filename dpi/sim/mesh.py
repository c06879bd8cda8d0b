"""Particles filling a closed triangle mesh (.obj, .ply, .stl): an object as a robot would have it
after reconstructing it from a depth camera, as the start of a scene.

The mesh is scaled so that its largest side is `size`, centred on the y axis and put on the floor;
points of a lattice inside it (an odd number of crossings along a ray) are thinned to exactly `count`
by farthest-point sampling, so they stay evenly spread.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dpi.errors import UserError

MESH_SUFFIXES = (".obj", ".ply", ".stl")
_RAY = np.array([1.0, 0.1234, 0.0567]) / np.linalg.norm([1.0, 0.1234, 0.0567])  # hits no edge of a regular mesh


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (V, 3) and triangles (F, 3) of a closed mesh file."""
    import trimesh

    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise UserError(f"{path}: expected a mesh file ({', '.join(MESH_SUFFIXES)})")
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as error:  # trimesh raises several kinds for a broken file
        raise UserError(f"{path}: not a readable mesh: {error}") from None
    if len(mesh.faces) == 0 or not mesh.is_watertight:
        raise UserError(f"{path}: the mesh is not closed (watertight), so it has no inside to fill")
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


def inside(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 2_000_000) -> np.ndarray:
    """Whether each point is inside the closed mesh: the ray from it crosses the surface an odd number
    of times (Moller-Trumbore). Shapes: points (P, 3) -> (P,) bool."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    e1, e2 = v1 - v0, v2 - v0
    h = np.cross(_RAY, e2)
    a = (e1 * h).sum(1)
    usable = np.abs(a) > 1e-12
    v0, e1, e2, h, f = v0[usable], e1[usable], e2[usable], h[usable], 1.0 / a[usable]
    crossings = np.zeros(len(points), np.int64)
    step = max(1, chunk // max(len(v0), 1))
    for first in range(0, len(points), step):
        s = points[first : first + step, None, :] - v0  # (p, F, 3)
        u = f * (s * h).sum(-1)
        q = np.cross(s, e1)
        v = f * (q @ _RAY)
        t = f * (q * e2).sum(-1)
        crossings[first : first + step] = ((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)).sum(1)
    return crossings % 2 == 1


def farthest_points(points: np.ndarray, count: int) -> np.ndarray:
    """`count` of the points, each the farthest from those chosen before (from the most central one)."""
    chosen = [int(np.argmin(((points - points.mean(0)) ** 2).sum(1)))]
    distance = ((points - points[chosen[0]]) ** 2).sum(1)
    for _ in range(count - 1):
        chosen.append(int(np.argmax(distance)))
        distance = np.minimum(distance, ((points - points[chosen[-1]]) ** 2).sum(1))
    return points[np.sort(chosen)]


def fill_mesh(path: str | Path, count: int, size: float, floor: float) -> np.ndarray:
    """`count` particles inside the mesh of `path`, scaled to a largest side of `size`, centred on the y
    axis, resting on y = floor. Shapes: -> (count, 3)."""
    if count < 1 or size <= 0:
        raise UserError(f"mesh fill: expected a positive count and size, got {count}, {size}")
    vertices, faces = load_mesh(path)
    low, high = vertices.min(0), vertices.max(0)
    vertices = (vertices - (low + high) / 2) * (size / (high - low).max())
    vertices[:, 1] += floor - vertices[:, 1].min()
    low, high = vertices.min(0), vertices.max(0)
    spacing = (np.prod(high - low) / count) ** (1 / 3)
    for _ in range(40):  # a finer lattice until it has at least `count` points inside
        axes = [np.arange(lo + spacing / 2, hi, spacing) for lo, hi in zip(low, high)]
        lattice = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        points = lattice[inside(lattice, vertices, faces)]
        if len(points) >= count:
            return farthest_points(points, count)
        spacing *= 0.9
    raise UserError(f"{path}: found {len(points)} of {count} particles inside the mesh")
