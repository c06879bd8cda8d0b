"""The state pipeline's first half: rollout frames -> FrameState (with history), and a state advanced
by predicted positions. Training samples, open-loop rollouts, pushforward and control all go through it.

A state at frame t holds the particles' positions at t, their velocities over frames t-H .. t and the
kinematic shapes' poses at t with their motion over steps t-H .. t (the control input: where a shape
goes next). Velocities follow the rollout file format: v_t = (p_t - p_{t-1}) / dt, v_0 = 0, unless
the rollout stores `velocities`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from dpi.io.rollouts import derive_velocities, step_velocities


@dataclass
class FrameState:
    """The state a graph is built from. Shapes: N particles, S shapes, H history."""

    positions: torch.Tensor  # (N, 3)
    velocities: torch.Tensor  # (N, H + 1, 3), oldest first
    shape_positions: torch.Tensor  # (S, 3)
    shape_velocities: torch.Tensor  # (S, H + 1, 3), motion over steps t-H .. t
    shape_quats: torch.Tensor  # (S, 4)
    rest_positions: torch.Tensor | None = None  # (N, 3), plastic scenes
    rest_velocities: torch.Tensor | None = None  # (N, H + 1, 3)


class Frames(Protocol):
    """Frame access of one rollout: a `Rollout` in memory or a rollout of a file (`RolloutFile.view`)."""

    def frames(self, name: str, start: int, stop: int) -> np.ndarray:
        """Frames start..stop-1 of a per-frame field, fewer where the rollout ends before `stop`.

        Shapes: -> (min(stop, T) - start, ...)."""

    def has(self, name: str) -> bool:
        """Whether the rollout stores the field."""


def read_states(frames: Frames, t: int, history: int, dt: float, plastic: bool) -> tuple[FrameState, FrameState]:
    """The states at t and at t + 1 (whose velocities are the truth's), from one read of frames
    t-H-1 .. t+1. Needs t + 1 < num_frames."""
    h = history

    def window(name: str) -> tuple[torch.Tensor, torch.Tensor]:
        """(H + 2, N, 3) velocities of frames t-H .. t+1 and (2, N, 3) positions of frames t, t+1."""
        values = frames.frames(name, max(t - h - 1, 0), t + 2)
        if t - h - 1 < 0:  # frame 0 has no predecessor: v_0 = 0
            values = np.concatenate([values[:1], values])
        return torch.from_numpy(derive_velocities(values, dt)[1:]), torch.from_numpy(values[-2:])

    velocities, positions = window("positions")
    if frames.has("velocities"):
        velocities = torch.from_numpy(frames.frames("velocities", t - h, t + 2))
    rest = window("rest_positions") if plastic else None
    shapes = _shape_states(frames, t, history, dt, count=2)

    def state(k: int) -> FrameState:
        return FrameState(
            positions=positions[k],
            velocities=velocities[k : k + h + 1].transpose(0, 1),
            shape_positions=shapes[k].shape_positions,
            shape_velocities=shapes[k].shape_velocities,
            shape_quats=shapes[k].shape_quats,
            rest_positions=None if rest is None else rest[1][k],
            rest_velocities=None if rest is None else rest[0][k : k + h + 1].transpose(0, 1),
        )

    return state(0), state(1)


def shape_state(frames: Frames, t: int, history: int, dt: float) -> FrameState:
    """The kinematic shapes at frame t (they follow the rollout); particle fields are None.

    The shapes' motion over steps t-H .. t needs frame t + 1; at the last frame it repeats the motion
    over the step before (`step_velocities`).
    """
    return _shape_states(frames, t, history, dt, count=1)[0]


def _shape_states(frames: Frames, t: int, history: int, dt: float, count: int) -> list[FrameState]:
    """`shape_state` of frames t .. t+count-1, from one read of each field."""
    if not frames.has("shape_positions"):
        empty = FrameState(None, None, torch.zeros(0, 3), torch.zeros(0, history + 1, 3), torch.zeros(0, 4))
        return [empty] * count
    # From one frame earlier where there is one, so that a window cut short by the rollout's end
    # still repeats a real step (as step_velocities over the whole rollout does).
    before = min(t - history, 1)
    window = frames.frames("shape_positions", t - history - before, t + count + 1)
    positions = window[before:]
    motion = torch.from_numpy(step_velocities(window, dt)[before:])
    quats = torch.from_numpy(frames.frames("shape_quats", t, t + count))
    return [
        FrameState(
            None,
            None,
            shape_positions=torch.from_numpy(positions[history + k]),
            shape_velocities=motion[k : k + history + 1].transpose(0, 1),
            shape_quats=quats[k],
        )
        for k in range(count)
    ]


def advance(
    state: FrameState, positions: torch.Tensor, rest_positions: torch.Tensor | None, shapes: FrameState, dt: float
) -> FrameState:
    """The state at t+1 from the state at t, the particles' (predicted) positions at t+1 and the shapes'
    state at t+1 (kinematic: they follow the rollout). Differentiable in `positions`.

    Shapes: positions, rest_positions (N, 3).
    """

    def shifted(history: torch.Tensor, now: torch.Tensor, before: torch.Tensor) -> torch.Tensor:
        return torch.cat([history[:, 1:], ((now - before) / dt)[:, None]], 1)

    rest = rest_positions is not None
    return FrameState(
        positions=positions,
        velocities=shifted(state.velocities, positions, state.positions),
        shape_positions=shapes.shape_positions,
        shape_velocities=shapes.shape_velocities,
        shape_quats=shapes.shape_quats,
        rest_positions=rest_positions,
        rest_velocities=shifted(state.rest_velocities, rest_positions, state.rest_positions) if rest else None,
    )
