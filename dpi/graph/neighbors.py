"""Radius neighbours: every ordered pair of points closer than the radius, self-pairs included.

Three backends that return the same pairs: torch-cluster, a scipy KD-tree (fastest on the CPU) and a
brute-force reference for tests. "Closer than" is strict (d < r), as in torch-cluster.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

BACKENDS = ("kdtree", "torch_cluster", "brute_force")


def radius_pairs(points: np.ndarray | torch.Tensor, radius: float, backend: str = "kdtree") -> torch.Tensor:
    """All ordered pairs within `radius`, self-pairs included, sorted by (receiver, sender).

    Shapes: points (N, 3) -> (2, E) long, row 0 the sender j, row 1 the receiver i.
    """
    if backend not in BACKENDS:
        raise ValueError(f"neighbor backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    points = torch.as_tensor(points, dtype=torch.float32)
    if backend == "kdtree":
        receiver, sender = _kdtree_pairs(points.numpy(), radius)
    elif backend == "torch_cluster":
        receiver, sender = _torch_cluster_pairs(points, radius)
    else:
        receiver, sender = _brute_force_pairs(points, radius)
    order = torch.argsort(receiver * points.shape[0] + sender)
    return torch.stack([sender[order], receiver[order]])


def _kdtree_pairs(points: np.ndarray, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    # query_pairs keeps d <= r; keep d < r in float32 to match torch-cluster exactly.
    gaps = points[pairs[:, 0]] - points[pairs[:, 1]]
    pairs = pairs[(gaps * gaps).sum(1) < np.float32(radius) ** 2]
    own = np.arange(points.shape[0])
    receiver = np.concatenate([pairs[:, 0], pairs[:, 1], own])
    sender = np.concatenate([pairs[:, 1], pairs[:, 0], own])
    return torch.from_numpy(receiver).long(), torch.from_numpy(sender).long()


def _torch_cluster_pairs(points: torch.Tensor, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    import torch_cluster

    n = points.shape[0]
    # The default cap (32) silently drops neighbours; n neighbours per point cannot be capped.
    receiver, sender = torch_cluster.radius(points, points, radius, max_num_neighbors=max(n, 1))
    return receiver, sender


def _brute_force_pairs(points: torch.Tensor, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    gaps = points[:, None, :] - points[None, :, :]
    receiver, sender = torch.nonzero((gaps * gaps).sum(-1) < np.float32(radius) ** 2, as_tuple=True)
    return receiver, sender
