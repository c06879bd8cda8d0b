"""Rollout videos: ground truth, prediction and per-particle error side by side, drawn with matplotlib.

One figure is made once and only its artists' data change per frame (scatter offsets and colours, box
edges), so a frame costs one canvas draw. Rollout positions are y-up (FleX); plots are z-up, so a point
(x, y, z) is drawn at (x, z, y).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only
import imageio.v2 as imageio  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

from dpi.errors import UserError  # noqa: E402
from dpi.graph.shapes import quat_to_matrix  # noqa: E402
from dpi.io.rollouts import Rollout  # noqa: E402
from dpi.materials import Material  # noqa: E402
from dpi.simulator import LearnedSimulator  # noqa: E402

MATERIAL_COLOURS = {Material.FLUID: "#3b7dd8", Material.RIGID: "#e4572e", Material.PLASTIC: "#c9a227"}
FORMATS = (".gif", ".mp4")
# the 12 edges of a box, as pairs of corner indices (corners in product([-1, 1], repeat=3) order)
_CORNERS = np.array(list(product([-1, 1], repeat=3)), dtype=np.float64)
_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if np.abs(_CORNERS[a] - _CORNERS[b]).sum() == 2]


@dataclass
class RolloutView:
    """What a video shows: a rollout (the truth, its materials and kinematic boxes) and a prediction of
    its particles. Shapes: predicted (T, N, 3) as rollout.positions."""

    title: str
    rollout: Rollout
    predicted: np.ndarray

    @property
    def truth(self) -> np.ndarray:
        return self.rollout.positions

    @property
    def material(self) -> np.ndarray:
        return self.rollout.material

    @property
    def num_frames(self) -> int:
        return self.rollout.num_frames

    def box_edges(self, t: int) -> np.ndarray:
        """The kinematic boxes' edges at frame t, drawn z-up. Shapes: -> (S * 12, 2, 3)."""
        rollout = self.rollout
        if rollout.num_shapes == 0:
            return np.zeros((0, 2, 3))
        rotation = quat_to_matrix(torch.from_numpy(rollout.shape_quats[t]).double()).numpy()  # (S, 3, 3)
        corners = np.einsum("sij,sqj->sqi", rotation, _CORNERS[None] * rollout.shape_half_extents[:, None])
        corners = corners + rollout.shape_positions[t][:, None]
        edges = corners[:, _EDGES]  # (S, 12, 2, 3)
        return edges.reshape(-1, 2, 3)[..., [0, 2, 1]]

    def errors(self) -> np.ndarray:
        """Per-particle distance between prediction and truth (m). Shapes: -> (T, N)."""
        distance = np.linalg.norm(self.predicted.astype(np.float64) - self.truth, axis=-1)
        return np.where(np.isfinite(distance), distance, np.nan)


def predicted_view(model: torch.nn.Module, rollout: Rollout, title: str) -> RolloutView:
    """The model's open-loop rollout of `rollout` beside the truth."""
    return RolloutView(title, rollout, LearnedSimulator(model).rollout([rollout])[0].positions)


class RolloutCanvas:
    """A figure of three 3-D panels (truth, prediction, error) that draws any frame of a RolloutView."""

    def __init__(self, view: RolloutView, dpi: int = 80, size: tuple[float, float] = (9.6, 3.6)):
        self.view = view
        self.fig = plt.figure(figsize=size, dpi=dpi)
        colours = np.array([matplotlib.colors.to_rgba(MATERIAL_COLOURS[Material(int(m))]) for m in view.material])
        errors = view.errors()
        finite = errors[np.isfinite(errors)]
        self.error_scale = float(np.percentile(finite, 99)) if finite.size and finite.max() > 0 else 1.0
        self.errors = errors
        low, high = self._bounds()
        self.panels = []
        for i, name in enumerate(("ground truth", "prediction", "error")):
            ax = self.fig.add_subplot(1, 3, i + 1, projection="3d")
            ax.set_xlim(low[0], high[0])
            ax.set_ylim(low[2], high[2])
            ax.set_zlim(low[1], high[1])
            ax.set_box_aspect((high[0] - low[0], high[2] - low[2], high[1] - low[1]))
            ax.set_axis_off()
            ax.view_init(elev=20, azim=-60)
            ax.set_title(name, fontsize=9)
            scatter = ax.scatter([], [], [], s=4, depthshade=False)
            scatter.set_color(colours if i < 2 else "k")
            boxes = Line3DCollection(np.zeros((0, 2, 3)), colors="0.3", linewidths=0.8)
            ax.add_collection3d(boxes, autolim=False)
            self.panels.append((ax, scatter, boxes))
        self.colormap = matplotlib.colormaps["viridis"]
        bar = matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(0, 100 * self.error_scale), self.colormap)
        self.fig.colorbar(bar, ax=self.panels[2][0], shrink=0.6, pad=0.02, label="error (cm)")
        self.counter = self.fig.text(0.01, 0.02, "", fontsize=8)
        self.fig.suptitle(view.title, fontsize=9)
        self.fig.subplots_adjust(left=0.0, right=0.93, bottom=0.05, top=0.88, wspace=0.0)

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Fixed axis limits from the ground truth and the boxes, with a margin."""
        points = self.view.truth.reshape(-1, 3)
        edges = np.concatenate([self.view.box_edges(t) for t in (0, self.view.num_frames - 1)]).reshape(-1, 3)
        if len(edges):
            points = np.concatenate([points, edges[:, [0, 2, 1]]])
        low, high = points.min(0), points.max(0)
        margin = 0.05 * (high - low).max()
        return low - margin, high + margin

    def draw(self, t: int) -> np.ndarray:
        """Frame t as an RGB image. Shapes: -> (H, W, 3) uint8."""
        view = self.view
        edges = view.box_edges(t)
        for i, (_, scatter, boxes) in enumerate(self.panels):
            points = (view.truth if i == 0 else view.predicted)[t][:, [0, 2, 1]]
            points = np.where(np.isfinite(points), points, np.nan)
            scatter._offsets3d = (points[:, 0], points[:, 1], points[:, 2])
            if i == 2:
                scatter.set_color(self.colormap(np.nan_to_num(self.errors[t] / self.error_scale).clip(0, 1)))
            boxes.set_segments(edges)
        self.counter.set_text(f"frame {t} / {view.num_frames - 1}")
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        plt.close(self.fig)


def check_format(out: Path) -> None:
    if out.suffix not in FORMATS:
        raise UserError(f"out={out}: expected a {' or '.join(FORMATS)} file name")


def write_video(view: RolloutView, out: Path, fps: int = 20, stride: int = 1, dpi: int = 80, progress=None) -> int:
    """The rollout as a GIF or MP4 (by `out`'s suffix), every `stride`-th frame; returns frames written."""
    out = Path(out)
    check_format(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    canvas = RolloutCanvas(view, dpi)
    frames = range(0, view.num_frames, stride)
    if out.suffix == ".mp4":
        writer = imageio.get_writer(out, fps=fps, codec="libx264", macro_block_size=8)
    else:
        writer = imageio.get_writer(out, mode="I", duration=1000 / fps, loop=0)
    try:
        with writer:
            for t in progress(frames) if progress else frames:
                writer.append_data(canvas.draw(t))
    finally:
        canvas.close()
    return len(frames)


def strip_image(view: RolloutView, dpi: int = 80) -> np.ndarray:
    """The first, middle and last frames stacked. Shapes: -> (3 H, W, 3) uint8."""
    canvas = RolloutCanvas(view, dpi)
    try:
        return np.concatenate([canvas.draw(t) for t in (0, view.num_frames // 2, view.num_frames - 1)], axis=0)
    finally:
        canvas.close()


def write_strip(view: RolloutView, out: Path, dpi: int = 80) -> None:
    """A still strip for documents (strip_image) as PNG."""
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    imageio.imwrite(out, strip_image(view, dpi))
