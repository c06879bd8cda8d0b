"""A control episode as one picture: the start, the target and each method's result side by side,
every result overlaid on the target so the mismatch shows. Rollout positions are y-up: FluidShake is
drawn from the side (x, y), RiceGrip from above (x, z) with height as colour, where the dents show.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

VIEWS = {"fluidshake": (0, 1, "x", "y"), "ricegrip": (0, 2, "x", "z")}


def write_episode_figure(
    path: Path,
    env: str,
    start: np.ndarray,
    target: np.ndarray,
    results: dict[str, tuple[np.ndarray, float]],
    title: str,
) -> None:
    """Shapes: start (N, 3), target (M, 3), results: method -> (positions (N, 3), Chamfer distance)."""
    a, b, label_a, label_b = VIEWS.get(env, (0, 1, "x", "y"))
    panels = [("start", start, None), ("target", target, None)] + [(m, p, c) for m, (p, c) in results.items()]
    everything = np.concatenate([start, target, *[p for _, p, _ in panels[2:]]])
    low, high = everything.min(0), everything.max(0)
    pad = 0.05 * (high - low).max()
    figure, axes = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 2.8), squeeze=False)
    for axis, (name, points, chamfer) in zip(axes[0], panels):
        if chamfer is not None:
            axis.scatter(target[:, a], target[:, b], s=2, c="#bbbbbb", label="target")
        if env == "ricegrip":
            axis.scatter(points[:, a], points[:, b], s=2, c=points[:, 1], cmap="viridis")
        else:
            axis.scatter(points[:, a], points[:, b], s=2, c="#3b7dd8")
        axis.set_title(name if chamfer is None else f"{name}\nChamfer {chamfer:.4f}", fontsize=9)
        axis.set_xlim(low[a] - pad, high[a] + pad)
        axis.set_ylim(low[b] - pad, high[b] + pad)
        axis.set_aspect("equal")
        axis.set_xlabel(label_a, fontsize=8)
        axis.tick_params(labelsize=6)
    axes[0][0].set_ylabel(label_b, fontsize=8)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=90)
    plt.close(figure)
