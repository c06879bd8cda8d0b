"""The learned model rolled out over candidate plans: one batch of graphs per step for all candidates,
graphs rebuilt from the predicted positions every step, differentiable in the shapes' poses and the
physical parameters (which relations exist is not differentiated: dpi.graph.builder).
"""

from __future__ import annotations

from dataclasses import replace

import torch

from dpi.graph.batched import StructureBatch, build_batch
from dpi.graph.builder import GraphBuilder, RolloutStructure
from dpi.io.rollouts import derive_velocities
from dpi.rollout import predict_positions
from dpi.state import FrameState, advance


def rollout_plans(
    model: torch.nn.Module,
    builder: GraphBuilder,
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
    dt = model.scene.dt
    history = window.shape[0] - 2
    count, steps = shape_positions.shape[0], shape_positions.shape[1] - history - 1
    shape_motion = (shape_positions[:, 1:] - shape_positions[:, :-1]) / dt  # (K, H + T, S, 3)

    def shapes_at(c: int, k: int) -> FrameState:
        """Plan c's shapes at frame t + k, with their motion over steps t+k-H .. t+k."""
        return FrameState(
            None,
            None,
            shape_positions=shape_positions[c, history + k],
            shape_velocities=shape_motion[c, k : k + history + 1].transpose(0, 1),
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
    n = structure.num_particles
    actual = positions.expand(count, -1, -1)
    together = StructureBatch.of([structure] * count) if count > 1 else None
    for k in range(steps):
        if count == 1:
            graph = builder.graph(structure, states[0], params=params)
        else:
            graph = build_batch(builder, together, states, params)
        actual, rest_next = predict_positions(model, graph, like=positions)
        actual = actual.reshape(count, n, 3)
        rest_next = rest_next.reshape(count, n, 3) if rest_next is not None else [None] * count
        if k + 1 < steps:
            states = [
                advance(state, actual[c], rest_next[c], shapes_at(c, k + 1), dt) for c, state in enumerate(states)
            ]
    return actual
