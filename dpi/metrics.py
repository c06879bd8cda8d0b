"""Metrics, one definition each (docs/architecture.md): rollout MSE, Chamfer distance."""

from __future__ import annotations

import numpy as np
import torch

from dpi.materials import Material

FIXED_STEPS = (1, 10, 30)


def step_mse(predicted: np.ndarray, truth: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Mean over particles and xyz of the squared error per frame. Shapes: (T, N, 3) -> (T,) in m^2."""
    error = (predicted.astype(np.float64) - truth.astype(np.float64)) ** 2
    if mask is not None:
        error = error[:, mask]
    return error.mean(axis=(1, 2))


def rollout_metrics(predicted: np.ndarray, truth: np.ndarray, material: np.ndarray) -> dict:
    """Rollout MSE over steps 1..T-1, at fixed steps, and per material (codes as in rollout files)."""
    per_step = step_mse(predicted, truth)
    out = {
        "rollout_mse": float(per_step[1:].mean()),
        **{f"mse_step_{s}": float(per_step[s]) for s in FIXED_STEPS if s < len(per_step)},
        f"mse_step_{len(per_step) - 1}": float(per_step[-1]),
    }
    for code in np.unique(material):
        out[f"rollout_mse_{Material(int(code)).label}"] = float(step_mse(predicted, truth, material == code)[1:].mean())
    return out


def chamfer_distance(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """mean_i min_j |x_i - y_j| + mean_j min_i |x_i - y_j| (Euclidean), over leading batch dims.

    Shapes: (..., N, 3), (..., M, 3) -> (...)."""
    distance = torch.cdist(x, y, compute_mode="donot_use_mm_for_euclid_dist")
    return distance.min(-1).values.mean(-1) + distance.min(-2).values.mean(-1)
