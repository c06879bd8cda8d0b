"""Deterministic k-means: the simulator's shape-matching clusters and the graph's roots both use it."""

from __future__ import annotations

import numpy as np


def kmeans(points: np.ndarray, k: int, seed: int = 0, iterations: int = 100) -> np.ndarray:
    """Deterministic k-means (k-means++ start from `seed`, then Lloyd). Shapes: (N, D) -> labels (N,)."""
    points = np.asarray(points, dtype=np.float64)
    rng = np.random.default_rng(seed)
    centres = [points[rng.integers(len(points))]]
    for _ in range(1, k):
        d2 = np.min(((points[:, None] - np.asarray(centres)[None]) ** 2).sum(-1), axis=1)
        total = d2.sum()
        pick = rng.choice(len(points), p=d2 / total) if total > 0 else rng.integers(len(points))
        centres.append(points[pick])
    centres = np.asarray(centres)
    labels = np.full(len(points), -1)
    for _ in range(iterations):
        new = np.argmin(((points[:, None] - centres[None]) ** 2).sum(-1), axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        for c in range(k):
            members = points[labels == c]
            if len(members):
                centres[c] = members.mean(0)
    return _relabel(labels)


def _relabel(labels: np.ndarray) -> np.ndarray:
    """Dense labels 0..k-1 in order of first appearance, so results do not depend on centre order."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))
    return rank[inverse]
