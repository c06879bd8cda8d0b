"""The state pipeline's second half: a state's graph on the model's device -> model -> next positions,
and open-loop rollouts made of such steps (graphs rebuilt from the model's own predictions).

Graphs are built on the CPU (the neighbour search runs there) and moved to the model's device and
floating-point type; predictions come back to the state's. Nothing here detaches, so a rollout run
with gradients enabled is differentiable in the particles' positions.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch_geometric.data import Data

from dpi.graph.batched import StructureBatch, build_batch
from dpi.graph.builder import GraphBuilder, RolloutStructure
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
    for key, value in graph.items():
        if torch.is_tensor(value) and value.is_floating_point() and value.dtype != dtype:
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


def rollout_statics(builder: GraphBuilder, rollout: Rollout, where: str) -> tuple[RolloutStructure, torch.Tensor]:
    """What is fixed over a rollout: its structure (from frame 0) and physical parameters (1, P)."""
    structure = builder.structure(
        rollout.positions[0], rollout.material, rollout.instance, rollout.clusters, rollout.shape_half_extents, where
    )
    return structure, builder.physical_params(rollout.attrs, where=where)


def first_state(rollout: Rollout, history: int, dt: float, plastic: bool) -> FrameState:
    """The state at frame H, where an open-loop rollout starts."""
    return read_states(rollout, history, history, dt, plastic)[0]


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
    return rollout_models(model, builder, [rollout], dt, [where], timer)[0]


@torch.no_grad()
def rollout_models(
    model: torch.nn.Module,
    builder: GraphBuilder,
    rollouts: Sequence[Rollout],
    dt: float,
    where: Sequence[str] | None = None,
    timer: StepTimer | None = None,
) -> list[RolloutPrediction]:
    """`rollout_model` of many rollouts advanced together: each step's graphs of all rollouts still
    running form one batch (built together: dpi.graph.batched), so the model runs once per step for
    all of them (docs/speed.md). `timer` counts a step of each rollout as a step.
    """
    was_training = model.training
    model.eval()
    timer = timer if timer is not None else StepTimer()
    h = builder.scene.history
    where = list(where) if where is not None else [f"rollout {i}" for i in range(len(rollouts))]
    runs = [_RolloutRun.start(builder, rollout, label, dt) for rollout, label in zip(rollouts, where)]
    together: tuple[list[int], StructureBatch, torch.Tensor] | None = None
    for t in range(h, max(r.rollout.num_frames for r in runs) - 1):
        active = [run for run in runs if not run.stopped and t < run.rollout.num_frames - 1]
        if not active:
            break
        started = time.perf_counter()
        if len(active) == 1:
            graph = builder.graph(active[0].structure, active[0].state, params=active[0].params)
        else:
            if together is None or together[0] != [id(run) for run in active]:  # changes only as runs end
                structures = StructureBatch.of([run.structure for run in active])
                together = ([id(run) for run in active], structures, torch.cat([run.params for run in active]))
            graph = build_batch(builder, together[1], [run.state for run in active], together[2])
        built = time.perf_counter()
        actual, rest = predict_positions(model, graph, like=active[0].state.positions)
        counts = [run.structure.num_particles for run in active]
        actual = actual.split(counts)
        rest = rest.split(counts) if rest is not None else [None] * len(active)
        timer.graph_seconds += built - started
        timer.model_seconds += time.perf_counter() - built
        timer.relations += graph.edge_index.shape[1]
        timer.steps += sum(run.step(t, a, r, dt) for run, a, r in zip(active, actual, rest))  # diverged: no step
    model.train(was_training)
    return [run.prediction() for run in runs]


@dataclass
class _RolloutRun:
    """One rollout of `rollout_models` in progress: its fixed structure, its state, what it predicted."""

    rollout: Rollout
    structure: RolloutStructure
    params: torch.Tensor
    state: FrameState
    positions: torch.Tensor
    rest: torch.Tensor | None
    stopped: bool = False

    @classmethod
    def start(cls, builder: GraphBuilder, rollout: Rollout, where: str, dt: float) -> _RolloutRun:
        scene = builder.scene
        plastic = scene.has_plastic
        return cls(
            rollout,
            *rollout_statics(builder, rollout, where),
            first_state(rollout, scene.history, dt, plastic),
            torch.from_numpy(rollout.positions).clone(),
            torch.from_numpy(rollout.rest_positions).clone() if plastic else None,
        )

    def step(self, t: int, actual: torch.Tensor, rest_next: torch.Tensor | None, dt: float) -> bool:
        """Take the prediction of frame t+1; False (and stop, the rest +inf) where it is not finite."""
        if not torch.isfinite(actual).all():
            self.positions[t + 1 :] = float("inf")
            if self.rest is not None:
                self.rest[t + 1 :] = float("inf")
            self.stopped = True
            return False
        self.positions[t + 1] = actual
        if self.rest is not None:
            self.rest[t + 1] = rest_next
        history = self.state.velocities.shape[1] - 1
        self.state = advance(self.state, actual, rest_next, shape_state(self.rollout, t + 1, history, dt), dt)
        return True

    def prediction(self) -> RolloutPrediction:
        return RolloutPrediction(self.positions.numpy(), None if self.rest is None else self.rest.numpy())
