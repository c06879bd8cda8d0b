"""Radius neighbours: every ordered pair of points closer than the radius, self-pairs included.

Four backends that return the same pairs: the simulator's cell grid (fastest on the CPU; the KD-tree
where points spread too far for its cells), a scipy KD-tree, torch-cluster and a brute-force reference
for tests. "Closer than" is strict (d < r) in float32, as in torch-cluster.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from scipy.spatial import cKDTree

from dpi.sim.kernels import REACH, neighbors

BACKENDS = ("grid", "kdtree", "torch_cluster", "brute_force")
DEFAULT_BACKEND = "grid"


def radius_pairs(points: np.ndarray | torch.Tensor, radius: float, backend: str = DEFAULT_BACKEND) -> torch.Tensor:
    """All ordered pairs within `radius`, self-pairs included, sorted by (receiver, sender).

    Shapes: points (N, 3) -> (2, E) long, row 0 the sender j, row 1 the receiver i.
    """
    if backend not in BACKENDS:
        raise ValueError(f"neighbor backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    points = torch.as_tensor(points, dtype=torch.float32)
    if backend == "grid":
        pairs = grid_pairs(points, points.double(), radius)
        if pairs is not None:
            return pairs
    if backend in ("grid", "kdtree"):
        receiver, sender = _kdtree_pairs(points.numpy(), radius)
    elif backend == "torch_cluster":
        receiver, sender = _torch_cluster_pairs(points, radius)
    else:
        receiver, sender = _brute_force_pairs(points, radius)
    order = torch.argsort(receiver * points.shape[0] + sender)
    return torch.stack([sender[order], receiver[order]])


def grid_cells(low: torch.Tensor, high: torch.Tensor, radius: float) -> torch.Tensor:
    """About how many cells `dpi.sim.kernels.neighbors` lays over points from `low` to `high`, per
    axis, its padding included. Shapes: (..., 3) -> (..., 3) float64."""
    return (high - low).double() * (REACH / radius) + 2 * REACH + 1


def _fits_grid(points: torch.Tensor, radius: float) -> bool:
    """Whether the grid's cell numbers and keys fit in int64 (a diverged rollout's positions may
    reach 1e19; points far apart only make the grid sparse)."""
    if points.shape[0] == 0:
        return True
    low, high = points.amin(0).double(), points.amax(0).double()
    farthest = float(torch.maximum(low.abs(), high.abs()).max()) * REACH / radius
    return math.isfinite(farthest) and farthest < 2**60 and float(grid_cells(low, high, radius).prod()) < 2**60


def grid_pairs(points: torch.Tensor, apart: torch.Tensor, radius: float) -> torch.Tensor | None:
    """`radius_pairs` of one or several point sets (the grid backend): the grid searches `apart` (the
    points in float64, sets moved away from each other), and keeps the pairs closer than `radius` in
    the float32 `points`; None where `apart` spreads too far for the grid.

    Shapes: points (N, 3) float32, apart (N, 3) float64 -> (2, E) sender, receiver, sorted by
    (receiver, sender).
    """
    if not _fits_grid(apart, radius):
        return None
    # the grid tests distances in float64: a slightly larger radius there, then the exact float32 test
    start, sender = neighbors(apart.numpy(), radius * (1 + 1e-5))
    receiver, sender = _sorted_rows(points.contiguous().numpy(), start, sender, np.float32(radius) ** 2)
    return torch.stack([torch.from_numpy(sender), torch.from_numpy(receiver)])


@njit(cache=True)
def _sorted_rows(points, start, sender, r2):
    """Each receiver's senders closer than sqrt(r2) in float32, itself included, in ascending order.

    Shapes: points (N, 3) float32; start (N + 1,), sender (K,) a CSR list without self-pairs
    -> receiver, sender (E,), sorted by (receiver, sender)."""
    n = points.shape[0]
    out_receiver = np.empty(sender.shape[0] + n, np.int64)
    out_sender = np.empty(sender.shape[0] + n, np.int64)
    m = 0
    for i in range(n):
        first = m
        for k in range(start[i], start[i + 1] + 1):
            j = sender[k] if k < start[i + 1] else i
            d0 = points[i, 0] - points[j, 0]
            d1 = points[i, 1] - points[j, 1]
            d2 = points[i, 2] - points[j, 2]
            if d0 * d0 + d1 * d1 + d2 * d2 < r2 or j == i:
                slot = m  # insertion sort: a row holds tens of senders
                while slot > first and out_sender[slot - 1] > j:
                    out_sender[slot] = out_sender[slot - 1]
                    slot -= 1
                out_sender[slot] = j
                out_receiver[m] = i
                m += 1
    return out_receiver[:m], out_sender[:m]


def _closer_in_float32(
    points: np.ndarray, receiver: np.ndarray, sender: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    gaps = points[receiver] - points[sender]
    closer = (gaps * gaps).sum(1) < np.float32(radius) ** 2
    return receiver[closer], sender[closer]


def _kdtree_pairs(points: np.ndarray, radius: float) -> tuple[torch.Tensor, torch.Tensor]:
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    # query_pairs keeps d <= r; keep d < r in float32 to match torch-cluster exactly.
    first, second = _closer_in_float32(points, pairs[:, 0], pairs[:, 1], radius)
    own = np.arange(points.shape[0])
    receiver = np.concatenate([first, second, own])
    sender = np.concatenate([second, first, own])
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
