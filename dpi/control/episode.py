"""One control episode in the ground-truth simulator: the live solver, what it did so far, the target.

The solver keeps the plastic objects' state (their rest shapes), so executing a plan continues the
same simulation; `copy()` branches it (the target is the episode's start run under a random plan).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from dpi.sim.solver import Boxes, Solver


@dataclass
class Episode:
    """The simulation of an episode. Shapes: N particles, S shapes; recorded frames oldest first."""

    solver: Solver
    x: np.ndarray  # (N, 3) positions now
    v: np.ndarray  # (N, 3) velocities now
    half_extents: np.ndarray  # (S, 3)
    material: np.ndarray  # (N,)
    clusters: np.ndarray  # (N,)
    attrs: dict  # the true physical parameters among them
    plastic: bool
    setup: Any = None  # the scene's set-up (dpi.sim.scenes), for the scene's control
    positions: list[np.ndarray] = field(default_factory=list)  # per frame (N, 3)
    rest: list[np.ndarray] = field(default_factory=list)  # per frame (N, 3), plastic scenes
    shape_positions: list[np.ndarray] = field(default_factory=list)  # per frame (S, 3)
    shape_quats: list[np.ndarray] = field(default_factory=list)  # per frame (S, 4)
    sim_steps: int = 0
    start_frame: int = 0  # frames recorded before the episode began (the history the model starts from)

    def __post_init__(self) -> None:
        if not self.positions:
            self.positions.append(self.x.astype(np.float32))
            if self.plastic:
                self.rest.append(self.x.astype(np.float32))

    @property
    def frame(self) -> int:
        """Frames executed since the episode began."""
        return len(self.positions) - 1 - self.start_frame

    def step(self, boxes_from: Boxes, boxes_to: Boxes) -> None:
        """One simulator step; the shapes move from `boxes_from` to `boxes_to`, which is recorded."""
        self.x, self.v = self.solver.step(self.x, self.v, boxes_from, boxes_to)
        self.positions.append(self.x.astype(np.float32))
        if self.plastic:
            self.rest.append(self.solver.rest_positions(len(self.x)).astype(np.float32))
        self.shape_positions.append(np.asarray(boxes_to.centres, np.float32))
        self.shape_quats.append(np.asarray(boxes_to.quats, np.float32))
        self.sim_steps += 1

    def record_shapes(self, boxes: Boxes) -> None:
        """The shapes' pose at the current frame, where no step put them there (the first frame)."""
        self.shape_positions.append(np.asarray(boxes.centres, np.float32))
        self.shape_quats.append(np.asarray(boxes.quats, np.float32))

    def copy(self) -> Episode:
        return copy.deepcopy(self)

    def frames(self, name: str, start: int, stop: int) -> np.ndarray:
        """Recorded frames start..stop-1 of a field named as in a rollout file: with `has`, the
        `dpi.state.Frames` of the simulation so far, so training's states read from it."""
        return np.stack(self._recorded()[name][start:stop])

    def has(self, name: str) -> bool:
        return name in self._recorded()

    def _recorded(self) -> dict[str, list[np.ndarray]]:
        fields = {"positions": self.positions, "shape_positions": self.shape_positions, "shape_quats": self.shape_quats}
        return fields | ({"rest_positions": self.rest} if self.plastic else {})

    def window(self, history: int, at: int | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The particles' frames at-H-1 .. at (recorded frames, the last by default; the first frame
        repeated before it), from which a state's velocities over steps t-H .. t follow.

        Shapes: -> (H + 2, N, 3) twice (the second None without plastic objects)."""
        at = len(self.positions) - 1 if at is None else at

        def last(frames: list[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.stack([frames[max(at - history - 1 + k, 0)] for k in range(history + 2)]))

        return last(self.positions), last(self.rest) if self.plastic else None

    def shape_window(self, history: int, at: int | None = None, until: int | None = None):
        """The shapes' poses at frames at-H .. until (the first repeated before it; `at` defaults to the
        last recorded frame, `until` to `at`). Shapes: -> (H + 1 + until - at, S, 3), (..., S, 4)."""
        at = len(self.shape_positions) - 1 if at is None else at
        until = at if until is None else until
        chosen = [max(i, 0) for i in range(at - history, until + 1)]
        positions = np.stack([self.shape_positions[i] for i in chosen])
        quats = np.stack([self.shape_quats[i] for i in chosen])
        return torch.from_numpy(positions), torch.from_numpy(quats)
