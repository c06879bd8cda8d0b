"""Normalisation statistics of the train split, stored beside it and recomputed when it changes.

Per dimension mean and std over all particles and frames of the train split of what the model reads:
positions, velocities (frames 1..T-1, where they are defined) and accelerations (frames 2..T-1), and
for plastic scenes the same of the rest positions. Stored as `<env>/train.stats.json`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dpi.errors import RolloutFileError
from dpi.io.atomic import write_text_atomic
from dpi.io.rollouts import Rollout, RolloutSet, derive_velocities

STATS_VERSION = 1


@dataclass
class Moments:
    """Running per-dimension mean and sum of squared deviations (Chan et al. parallel update)."""

    count: float
    mean: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, dim: int = 3) -> Moments:
        return cls(0.0, np.zeros(dim), np.zeros(dim))

    def add(self, values: np.ndarray) -> None:
        """values: (..., D)"""
        flat = values.reshape(-1, values.shape[-1]).astype(np.float64)
        if flat.shape[0] == 0:
            return
        n, mean = float(flat.shape[0]), flat.mean(0)
        m2 = ((flat - mean) ** 2).sum(0)
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * n / total
        self.m2 = self.m2 + m2 + delta**2 * self.count * n / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        std = np.sqrt(self.m2 / max(self.count, 1.0))
        return np.where(std > 0, std, 1.0)  # a constant dimension is left unscaled

    def to_json(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "count": self.count}


def rollout_moments(rollout: Rollout, dt: float, moments: dict[str, Moments]) -> None:
    """Add one rollout's positions, velocities and accelerations (actual, and rest if plastic)."""
    series = {"": (rollout.positions, rollout.particle_velocities(dt))}
    if rollout.rest_positions is not None:
        series["rest_"] = (rollout.rest_positions, derive_velocities(rollout.rest_positions, dt))
    for prefix, (positions, velocities) in series.items():
        accelerations = velocities[2:] - velocities[1:-1]
        for name, values in (("position", positions), ("velocity", velocities[1:]), ("acceleration", accelerations)):
            moments.setdefault(prefix + name, Moments.empty()).add(values)


def fingerprint(paths: Sequence[Path]) -> list[list]:
    """What identifies the train files' content cheaply: name, size and modification time of each."""
    return [[p.name, os.stat(p).st_size, os.stat(p).st_mtime_ns] for p in paths]


def stats_path(train_paths: Sequence[Path]) -> Path:
    return train_paths[0].parent / "train.stats.json"


def compute_stats(rollouts: RolloutSet) -> dict[str, dict]:
    moments: dict[str, Moments] = {}
    for index in range(len(rollouts)):
        rollout_moments(rollouts.rollout(index), rollouts.dt, moments)
    return {name: m.to_json() for name, m in sorted(moments.items())}


def load_or_compute_stats(train: RolloutSet) -> dict[str, dict[str, list]]:
    """Statistics of `train`, read from its stats file when that matches the files, else recomputed."""
    path = stats_path(train.paths)
    current = fingerprint(train.paths)
    if path.exists():
        try:
            stored = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise RolloutFileError(f"{path}: unreadable statistics file ({error}); delete it to recompute") from None
        if stored.get("version") == STATS_VERSION and stored.get("fingerprint") == current:
            return stored["stats"]
    stats = compute_stats(train)
    write_text_atomic(path, json.dumps({"version": STATS_VERSION, "fingerprint": current, "stats": stats}, indent=1))
    return stats
