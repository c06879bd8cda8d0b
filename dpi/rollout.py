"""The state pipeline's second half: a state's graph on the model's device -> model -> next positions,
and open-loop rollouts made of such steps (graphs rebuilt from the model's own predictions).

Graphs are built on the CPU (the neighbour search runs there) and moved to the model's device and
floating-point type; predictions come back to the state's. Nothing here detaches, so a rollout run
with gradients enabled is differentiable in the particles' positions.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
from torch_geometric.data import Data

from dpi.graph.builder import GraphBuilder
from dpi.io.rollouts import Rollout
from dpi.model.motion import next_positions
from dpi.state import FrameState, advance, read_states, shape_state


@dataclass
class RolloutPrediction:
    positions: np.ndarray  # (T, N, 3); frames 0..H are the ground truth
    rest_positions: np.ndarray | None  # (T, N, 3) in plastic scenes


@dataclass
class StepTimer:
    """Seconds spent building graphs and running the model, over `steps` steps with `relations` in all."""

    graph_seconds: float = 0.0
    model_seconds: float = 0.0
    steps: int = 0
    relations: int = 0


def model_device(model: torch.nn.Module) -> tuple[torch.device, torch.dtype]:
    """Where a model's parameters (or, without any, its buffers) live, and their floating-point type."""
    tensor = next(model.parameters(), None)
    if tensor is None:
        tensor = next((b for b in model.buffers() if b.is_floating_point()), torch.zeros(()))
    return tensor.device, tensor.dtype


def to_model(graph: Data, model: torch.nn.Module) -> Data:
    """The graph on the model's device, its floating-point tensors in the model's type."""
    device, dtype = model_device(model)
    graph = graph.to(device)
    if dtype != torch.float32:
        for key, value in graph.items():
            if torch.is_tensor(value) and value.is_floating_point():
                graph[key] = value.to(dtype)
    return graph


def predict_positions(
    model: torch.nn.Module, graph: Data, like: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """One model step: the particles' positions (and rest positions) at t+1 of a graph built at t, on
    the device and in the type of `like`. Shapes: -> (P, 3), (P, 3) | None over the graph's particles."""
    scene = model.scene
    graph = to_model(graph, model)
    actual, rest = next_positions(graph, model(graph), model.normalizer, scene.dt, scene.has_plastic)
    back = {"device": like.device, "dtype": like.dtype}
    return actual.to(**back), None if rest is None else rest.to(**back)


def first_state(rollout: Rollout, history: int, dt: float, plastic: bool) -> FrameState:
    """The state at frame H, where an open-loop rollout starts."""
    return read_states(rollout, history, history, dt, plastic)[0]


@torch.no_grad()
def rollout_model(
    model: torch.nn.Module,
    builder: GraphBuilder,
    rollout: Rollout,
    dt: float,
    where: str = "rollout",
    timer: StepTimer | None = None,
) -> RolloutPrediction:
    """Predict frames H+1..T-1 from the first H+1 ground-truth frames; kinematic shapes follow the truth.

    A rollout that diverges (a predicted position not finite) ends there: its remaining frames are
    +inf, so its errors are infinite rather than the rollout failing.
    """
    was_training = model.training
    model.eval()
    timer = timer if timer is not None else StepTimer()
    scene = builder.scene
    h, plastic = scene.history, scene.has_plastic
    structure = builder.structure(
        rollout.positions[0],
        rollout.material,
        rollout.instance,
        rollout.clusters,
        rollout.shape_half_extents,
        where=where,
    )
    params = builder.physical_params(rollout.attrs, where=where)
    positions = torch.from_numpy(rollout.positions).clone()
    rest = torch.from_numpy(rollout.rest_positions).clone() if plastic else None
    state = first_state(rollout, h, dt, plastic)
    for t in range(h, rollout.num_frames - 1):
        started = time.perf_counter()
        graph = builder.graph(structure, state, params=params)
        built = time.perf_counter()
        actual, rest_next = predict_positions(model, graph, like=state.positions)
        if not torch.isfinite(actual).all():
            positions[t + 1 :] = float("inf")
            if plastic:
                rest[t + 1 :] = float("inf")
            break
        timer.graph_seconds += built - started
        timer.model_seconds += time.perf_counter() - built
        timer.steps += 1
        timer.relations += graph.edge_index.shape[1]
        positions[t + 1] = actual
        if plastic:
            rest[t + 1] = rest_next
        state = advance(state, actual, rest_next, shape_state(rollout, t + 1, h, dt), dt)
    model.train(was_training)
    return RolloutPrediction(positions.numpy(), None if rest is None else rest.numpy())
