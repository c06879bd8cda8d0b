"""Whether a predicted rollout stays physical: every particle within one particle spacing of the scene's
bounds at every step, and the last frame's spacing and neighbour counts within 25% of the truth's.

The bounds are `env.boundary`'s faces and, for an env whose shapes hold its particles (`env.container`:
FluidShake's box), the box the shapes span at each frame. One particle spacing is the median
nearest-neighbour distance of the true first frame. The statistics are those of docs/simulator.md
(`dpi/bench/flex_compare.py`): the median nearest-neighbour spacing and the mean neighbours within 0.08 m.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

from dpi.graph.shapes import quat_to_matrix
from dpi.io.rollouts import Rollout

NEIGHBOUR_RADIUS = 0.08  # m, as docs/simulator.md counts neighbours
CLOSE = 0.25  # the last frame's statistics within this fraction of the truth's


def spacing(frame: np.ndarray) -> float:
    """Median nearest-neighbour distance. Shapes: (N, 3) -> ()."""
    return float(np.median(cKDTree(frame).query(frame, 2)[0][:, 1]))


def neighbours(frame: np.ndarray) -> float:
    """Mean count of other particles within NEIGHBOUR_RADIUS. Shapes: (N, 3) -> ()."""
    return float(np.mean([len(n) - 1 for n in cKDTree(frame).query_ball_point(frame, NEIGHBOUR_RADIUS)]))


def shape_boxes(truth: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """The axis-aligned box all kinematic shapes span at each frame. Shapes: -> lower, upper (T, 3)."""
    rotation = quat_to_matrix(torch.as_tensor(truth.shape_quats, dtype=torch.float64).reshape(-1, 4)).numpy()
    rotation = rotation.reshape(*truth.shape_quats.shape[:2], 3, 3)  # (T, S, 3, 3)
    reach = np.einsum("tsij,sj->tsi", np.abs(rotation), truth.shape_half_extents)  # (T, S, 3)
    return (truth.shape_positions - reach).min(1), (truth.shape_positions + reach).max(1)


def scene_bounds(truth: Rollout, boundary: dict, container: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the lower and upper bound of each axis (-inf / +inf where none): `boundary`'s faces, and
    with `container` (the env's shapes hold its particles) the box the shapes span. Shapes: -> (T, 3), (T, 3)."""
    frames = truth.positions.shape[0]
    faces = {side: [np.nan if f is None else f for f in boundary.get(side, [None] * 3)] for side in ("lower", "upper")}
    lower = np.tile(np.nan_to_num(np.array(faces["lower"], float), nan=-np.inf), (frames, 1))
    upper = np.tile(np.nan_to_num(np.array(faces["upper"], float), nan=np.inf), (frames, 1))
    if container and truth.num_shapes:
        box_lower, box_upper = shape_boxes(truth)
        lower, upper = np.maximum(lower, box_lower), np.minimum(upper, box_upper)
    return lower, upper


def farthest_outside(positions: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """The largest distance (m) of any particle outside the bounds at any frame; 0 when all stay inside,
    inf when a position is not finite. Shapes: positions (T, N, 3), lower, upper (T, 3) -> ()."""
    if not np.isfinite(positions).all():
        return float("inf")
    excess = np.maximum(lower[:, None] - positions, 0) + np.maximum(positions - upper[:, None], 0)
    return float(np.linalg.norm(excess, axis=-1).max())


def check_rollout(predicted: np.ndarray, truth: Rollout, boundary: dict, container: bool = False) -> dict:
    """The check on one predicted rollout. Shapes: predicted (T, N, 3) as `truth.positions`."""
    step = spacing(truth.positions[0])
    out = {"spacing": step, "outside_m": farthest_outside(predicted, *scene_bounds(truth, boundary, container))}
    out["inside"] = out["outside_m"] <= step
    finite = np.isfinite(predicted[-1]).all()
    for name, statistic in (("spacing", spacing), ("neighbours", neighbours)):
        ratio = statistic(predicted[-1]) / statistic(truth.positions[-1]) if finite else float("nan")
        out[f"last_{name}_ratio"] = float(ratio)
    out["statistics_close"] = bool(
        finite and all(abs(out[f"last_{n}_ratio"] - 1) <= CLOSE for n in ("spacing", "neighbours"))
    )
    out["physical"] = bool(out["inside"] and out["statistics_close"])
    return out
