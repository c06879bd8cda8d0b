"""The learned model rolled out over candidate plans: one batch of graphs per step for all candidates,
graphs rebuilt from the predicted positions every step, differentiable in the shapes' poses and the
physical parameters (which relations exist is not differentiated: dpi.graph.builder).
"""

from __future__ import annotations

import torch
from torch_geometric.data import Batch

from dpi.graph.builder import GraphBuilder, RolloutStructure
from dpi.rollout import predict_positions
from dpi.state import FrameState


def _velocities(window: torch.Tensor, dt: float) -> torch.Tensor:
    """Shapes: (..., H + 2, N, 3) positions -> (..., N, H + 1, 3) velocities over steps t-H .. t."""
    return ((window[..., 1:, :, :] - window[..., :-1, :, :]) / dt).transpose(-3, -2)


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
    positions = window[-1].expand(count, -1, -1)
    velocities = _velocities(window, dt).expand(count, -1, -1, -1)
    rest = rest_window[-1].expand(count, -1, -1) if rest_window is not None else None
    rest_velocities = _velocities(rest_window, dt).expand(count, -1, -1, -1) if rest_window is not None else None
    shape_motion = (shape_positions[:, 1:] - shape_positions[:, :-1]) / dt  # (K, H + T, S, 3)
    n = structure.num_particles
    for k in range(steps):
        graphs = []
        for c in range(count):
            state = FrameState(
                positions=positions[c],
                velocities=velocities[c],
                shape_positions=shape_positions[c, history + k],
                shape_velocities=shape_motion[c, k : k + history + 1].transpose(0, 1),
                shape_quats=shape_quats[c, history + k],
                rest_positions=None if rest is None else rest[c],
                rest_velocities=None if rest is None else rest_velocities[c],
            )
            graphs.append(builder.graph(structure, state, params=params[c : c + 1]))
        graph = graphs[0] if count == 1 else Batch.from_data_list(graphs)
        actual, rest_next = predict_positions(model, graph, like=positions)
        actual = actual.reshape(count, n, 3)
        velocities = torch.cat([velocities[:, :, 1:], ((actual - positions) / dt)[:, :, None]], 2)
        positions = actual
        if rest is not None:
            rest_next = rest_next.reshape(count, n, 3)
            rest_velocities = torch.cat([rest_velocities[:, :, 1:], ((rest_next - rest) / dt)[:, :, None]], 2)
            rest = rest_next
    return positions
