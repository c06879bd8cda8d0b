"""Kinematic boxes: distances from particles to their surfaces, the contacts that follow, and the
container their walls make."""

from __future__ import annotations

import torch


def quat_to_matrix(quats: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of quaternions, normalised here (a zero one gives the identity).

    Shapes: (..., 4) (x, y, z, w) -> (..., 3, 3)."""
    x, y, z, w = quats.unbind(-1)
    # the norm written out: each matrix the same whatever the batch around it
    norm = (x * x + y * y + z * z + w * w).clamp_min(1e-24).sqrt()  # clamped first: finite gradients at 0
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return torch.stack(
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
        -1,
    ).reshape(*quats.shape[:-1], 3, 3)


def container_faces(
    centres: torch.Tensor, quats: torch.Tensor, half_extents: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The inner face of each wall of a container made of boxes: a point on it and its normal into the
    container. A wall's thickness is its thinnest axis; inside is the side the walls' mean centre is on.

    Shapes: centres, half_extents (S, 3), quats (S, 4) -> points, normals (S, 3).
    """
    axis = half_extents.argmin(1)
    walls = torch.arange(len(axis), device=axis.device)
    normal = quat_to_matrix(quats)[walls, :, axis]  # the rotated thin axis
    side = torch.sign(((centres.mean(0) - centres) * normal).sum(1, keepdim=True))
    inward = side * normal
    return centres + inward * half_extents[walls, axis][:, None], inward


def contained(
    points: torch.Tensor,
    centres: torch.Tensor,
    quats: torch.Tensor,
    half_extents: torch.Tensor,
    lower: torch.Tensor,
    upper: torch.Tensor,
) -> torch.Tensor:
    """The points moved back onto the inner face of any container wall they went past, then into the
    static faces `lower` / `upper` (per axis; -inf / +inf where open). Differentiable in every input.

    Shapes: points (N, 3); centres, half_extents (S, 3); quats (S, 4); lower, upper (3,) -> (N, 3).
    """
    if len(centres):
        faces, inward = container_faces(centres, quats, half_extents)
        depth = ((faces - points[:, None]) * inward).sum(-1).clamp_min(0)  # (N, S) past each face
        points = points + (depth[..., None] * inward).sum(1)
    return torch.minimum(torch.maximum(points, lower), upper)


def box_surface_distance(
    points: torch.Tensor, centres: torch.Tensor, quats: torch.Tensor, half_extents: torch.Tensor
) -> torch.Tensor:
    """Signed distance of every point to every box surface (negative inside).

    Shapes: points (N, 3), centres (S, 3), quats (S, 4), half_extents (S, 3) -> (N, S).
    """
    return rotated_box_distance(points, centres, quat_to_matrix(quats), half_extents)


def rotated_box_distance(
    points: torch.Tensor, centres: torch.Tensor, rotation: torch.Tensor, half_extents: torch.Tensor
) -> torch.Tensor:
    """`box_surface_distance` from rotation matrices, the boxes the same for every point or each
    point's own (graphs built together). Every value is the same either way: products and sums are
    written out instead of reduced.

    Shapes: points (N, 3); centres, half_extents (S, 3) or (N, S, 3); rotation (S, 3, 3) or
    (N, S, 3, 3) -> (N, S).
    """
    gap = points[:, None] - centres  # (N, S, 3)
    rows = rotation[..., 0, :], rotation[..., 1, :], rotation[..., 2, :]
    local = gap[..., :1] * rows[0] + gap[..., 1:2] * rows[1] + gap[..., 2:] * rows[2]
    excess = local.abs() - half_extents  # (N, S, 3): R^T (p - c) against the half extents
    e = excess.clamp_min(0)
    outside = (e[..., 0] * e[..., 0] + e[..., 1] * e[..., 1] + e[..., 2] * e[..., 2]).sqrt()
    inside = torch.maximum(torch.maximum(excess[..., 0], excess[..., 1]), excess[..., 2]).clamp_max(0)
    return outside + inside


def box_surface_offsets(
    points: torch.Tensor, centres: torch.Tensor, quats: torch.Tensor, half_extents: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Offset from each point to the nearest point of its box's surface, and the signed distance
    (negative inside). Inside, the nearest surface point lies on the face closest to the point.

    Shapes: points, centres, half_extents (E, 3), quats (E, 4) -> offsets (E, 3), distances (E,).
    """
    rotation = quat_to_matrix(quats)  # (E, 3, 3)
    local = torch.einsum("eji,ej->ei", rotation, points - centres)  # R^T (p - c)
    surface = torch.maximum(torch.minimum(local, half_extents), -half_extents)
    depth = half_extents - local.abs()  # > 0 on every axis inside
    inside = (depth > 0).all(dim=1)
    if inside.any():
        axis = depth[inside].argmin(dim=1, keepdim=True)
        face = (
            torch.sign(local[inside].gather(1, axis)) + (local[inside].gather(1, axis) == 0).float()
        ) * half_extents[inside].gather(1, axis)
        surface[inside] = surface[inside].scatter(1, axis, face)
    offsets = torch.einsum("eij,ej->ei", rotation, surface - local)
    distances = offsets.norm(dim=1)
    return offsets, torch.where(inside, -distances, distances)


def contact_pairs(
    points: torch.Tensor, centres: torch.Tensor, quats: torch.Tensor, half_extents: torch.Tensor, radius: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Particles closer than `radius` to a box surface (or inside it).

    Shapes: -> (particle (C,), shape (C,)) long, sorted by shape then particle.
    """
    if centres.shape[0] == 0:
        empty = torch.zeros(0, dtype=torch.long)
        return empty, empty
    near = box_surface_distance(points, centres, quats, half_extents) < radius
    shape, particle = torch.nonzero(near.T, as_tuple=True)
    return particle, shape
