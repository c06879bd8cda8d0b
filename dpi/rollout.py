"""Open-loop rollouts of a model: graphs rebuilt from its own predictions each step."""
from __future__ import annotations

from dataclasses import dataclass

import time

import numpy as np
import torch

from dpi.graph.builder import FrameState, GraphBuilder
from dpi.io.rollouts import Rollout, derive_velocities, step_velocities
from dpi.model.motion import next_positions


@dataclass
class RolloutPrediction:
    positions: np.ndarray                # (T, N, 3); frames 0..H are the ground truth
    rest_positions: np.ndarray | None    # (T, N, 3) in plastic scenes


@dataclass
class StepTimer:
    """Seconds spent building graphs and running the model, over `steps` steps with `relations` in all."""

    graph_seconds: float = 0.0
    model_seconds: float = 0.0
    steps: int = 0
    relations: int = 0


def advance(state: FrameState, positions: torch.Tensor, rest_positions: torch.Tensor | None, shapes: FrameState,
            dt: float) -> FrameState:
    """The state at t+1 from the state at t, the particles' (predicted) positions at t+1 and the shapes'
    state at t+1 (kinematic: they follow the truth). Shapes: positions (N, 3)."""
    def shifted(history: torch.Tensor, now: torch.Tensor, before: torch.Tensor) -> torch.Tensor:
        return torch.cat([history[:, 1:], ((now - before) / dt)[:, None]], 1)

    rest = rest_positions is not None
    return FrameState(
        positions=positions, velocities=shifted(state.velocities, positions, state.positions),
        shape_positions=shapes.shape_positions, shape_velocities=shapes.shape_velocities,
        shape_quats=shapes.shape_quats, rest_positions=rest_positions,
        rest_velocities=shifted(state.rest_velocities, rest_positions, state.rest_positions) if rest else None)


@torch.no_grad()
def rollout_model(model: torch.nn.Module, builder: GraphBuilder, rollout: Rollout, dt: float,
                  where: str = "rollout", timer: StepTimer | None = None) -> RolloutPrediction:
    """Predict frames H+1..T-1 from the first H+1 ground-truth frames; kinematic shapes follow the truth.

    A rollout that diverges (a predicted position not finite) ends there: its remaining frames are
    +inf, so its errors are infinite rather than the rollout failing.
    """
    was_training = model.training
    model.eval()
    timer = timer if timer is not None else StepTimer()
    scene = builder.scene
    h, plastic = scene.history, scene.has_plastic
    structure = builder.structure(rollout.positions[0], rollout.material, rollout.instance, rollout.clusters,
                                  rollout.shape_half_extents, where=where)
    params = builder.physical_params(rollout.attrs, where=where)
    shape_positions = torch.zeros(rollout.num_frames, 0, 3) if rollout.shape_positions is None \
        else torch.from_numpy(rollout.shape_positions)
    shape_quats = torch.zeros(rollout.num_frames, 0, 4) if rollout.shape_quats is None \
        else torch.from_numpy(rollout.shape_quats)
    shape_velocities = torch.from_numpy(step_velocities(shape_positions.numpy(), dt))

    def shapes_at(t: int) -> FrameState:
        return FrameState(positions=None, velocities=None, shape_positions=shape_positions[t],
                          shape_velocities=shape_velocities[t - h:t + 1].transpose(0, 1), shape_quats=shape_quats[t])

    positions = torch.from_numpy(rollout.positions).clone()
    rest = torch.from_numpy(rollout.rest_positions).clone() if plastic else None
    state = shapes_at(h)
    state.positions = positions[h]
    state.velocities = torch.from_numpy(rollout.particle_velocities(dt)[: h + 1]).transpose(0, 1)  # (N, H + 1, 3)
    if plastic:
        state.rest_positions = rest[h]
        state.rest_velocities = torch.from_numpy(derive_velocities(rollout.rest_positions, dt)[: h + 1]).transpose(0, 1)
    for t in range(h, rollout.num_frames - 1):
        started = time.perf_counter()
        graph = builder.graph(structure, state, params=params)
        built = time.perf_counter()
        actual, rest_next = next_positions(graph, model(graph), model.normalizer, dt, plastic)
        if not torch.isfinite(actual).all():
            positions[t + 1:] = float("inf")
            if plastic:
                rest[t + 1:] = float("inf")
            break
        timer.graph_seconds += built - started
        timer.model_seconds += time.perf_counter() - built
        timer.steps += 1
        timer.relations += graph.edge_index.shape[1]
        positions[t + 1] = actual
        if plastic:
            rest[t + 1] = rest_next
        state = advance(state, actual, rest_next, shapes_at(t + 1), dt)
    model.train(was_training)
    return RolloutPrediction(positions.numpy(), None if rest is None else rest.numpy())
