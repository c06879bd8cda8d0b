"""The learned model rolled out over candidate plans: one batch of graphs per step for all candidates,
graphs rebuilt from the predicted positions every step, differentiable in the shapes' poses and the
physical parameters (which relations exist is not differentiated: dpi.graph.builder).
"""

from __future__ import annotations

from dataclasses import replace

import torch

from dpi.io.rollouts import derive_velocities
from dpi.simulator import LearnedSimulator, RolloutStructure
from dpi.state import FrameState


def rollout_plans(
    simulator: LearnedSimulator,
    structure: RolloutStructure,
    window: torch.Tensor,
    rest_window: torch.Tensor | None,
    shape_positions: torch.Tensor,
    shape_quats: torch.Tensor,
    params: torch.Tensor,
) -> torch.Tensor:
    """Positions of the particles after T steps under each of K plans, from the current frame t.

    The state at t: the particles' frames t-H-1 .. t (`window`, the same for every plan); the shapes'
    poses at frames t-H .. t+T under each plan. A step's shape motion is where the shapes go next, as
    in training (dpi.state).

    Shapes: window, rest_window (H + 2, N, 3); shape_positions (K, H + 1 + T, S, 3); shape_quats
    (K, H + 1 + T, S, 4); params (K, P) -> (K, N, 3).
    """
    dt = simulator.scene.dt
    history = window.shape[0] - 2
    count, steps = shape_positions.shape[0], shape_positions.shape[1] - history - 1
    motion = (shape_positions[:, 1:] - shape_positions[:, :-1]) / dt  # (K, H + T, S, 3)

    def shapes_at(c: int, k: int) -> FrameState:
        """Plan c's shapes at frame t + k, with their motion over steps t+k-H .. t+k (at the plan's
        end, where no step follows, over the steps before: as dpi.state repeats a rollout's last)."""
        first = min(k, steps - 1) if steps else 0
        return FrameState(
            None,
            None,
            shape_positions=shape_positions[c, history + k],
            shape_velocities=motion[c, first : first + history + 1].transpose(0, 1),
            shape_quats=shape_quats[c, history + k],
        )

    def particles(frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The window's last frame and its velocities over steps t-H .. t: (N, 3), (N, H + 1, 3)."""
        return frames[-1], torch.from_numpy(derive_velocities(frames.numpy(), dt)[1:]).transpose(0, 1)

    positions, velocities = particles(window)
    rest, rest_velocities = particles(rest_window) if rest_window is not None else (None, None)
    states = [
        replace(
            shapes_at(c, 0),
            positions=positions,
            velocities=velocities,
            rest_positions=rest,
            rest_velocities=rest_velocities,
        )
        for c in range(count)
    ]
    final = simulator.unroll([structure] * count, states, params, [steps] * count, shapes_at)
    return torch.stack([state.positions for state in final])
