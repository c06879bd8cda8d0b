"""Kinematic boxes: distances from particles to their surfaces, and the contacts that follow."""

from __future__ import annotations

import torch


def quat_to_matrix(quats: torch.Tensor) -> torch.Tensor:
    """Rotation matrices of quaternions, normalised here (a zero one gives the identity).

    Shapes: (S, 4) (x, y, z, w) -> (S, 3, 3)."""
    q = quats / quats.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    x, y, z, w = q.unbind(-1)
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
    ).reshape(*q.shape[:-1], 3, 3)


def box_surface_distance(
    points: torch.Tensor, centres: torch.Tensor, quats: torch.Tensor, half_extents: torch.Tensor
) -> torch.Tensor:
    """Signed distance of every point to every box surface (negative inside).

    Shapes: points (N, 3), centres (S, 3), quats (S, 4), half_extents (S, 3) -> (N, S).
    """
    rotation = quat_to_matrix(quats)  # (S, 3, 3)
    local = torch.einsum("sji,nsj->nsi", rotation, points[:, None] - centres[None])  # R^T (p - c)
    excess = local.abs() - half_extents[None]  # (N, S, 3)
    outside = excess.clamp_min(0).norm(dim=-1)
    inside = excess.max(dim=-1).values.clamp_max(0)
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
