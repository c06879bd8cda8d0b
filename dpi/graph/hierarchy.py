"""Roots of hierarchical objects: which particles each root gathers, and the root relations."""

from __future__ import annotations

import numpy as np

from dpi.clustering import kmeans
from dpi.errors import ConfigError


def object_roots(positions0: np.ndarray, stored: np.ndarray, roots: int, name: str, seed: int = 0) -> np.ndarray:
    """Root label (0..roots-1) of each particle of one object.

    The file's cluster labels are used as they are when they are exactly 0..roots-1; otherwise k-means
    on the first frame. Shapes: positions0 (M, 3), stored (M,) -> (M,).
    """
    if roots > len(positions0):
        raise ConfigError(f"model.roots: {roots} roots for object {name!r} of {len(positions0)} particles")
    if np.array_equal(np.unique(stored), np.arange(roots)):
        return stored.astype(np.int64)
    return kmeans(positions0, roots, seed=seed)
