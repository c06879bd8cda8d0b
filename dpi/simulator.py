"""The learned simulator: what turns states into next states, in one place (after learning_to_simulate's
`LearnedSimulator`).

It owns the model (the learned core: features, propagation, motion predictors), the graph builder, the
normalisation of the targets and its inverse, the integration p_t+1 = p_t + v_t+1 dt, and, for a model
that asks for it (`contain`), the container: predicted particles moved back out of its walls. Training
(its targets), rollouts, evaluation, pushforward, control's candidates, videos and timing all step
through it; nothing else integrates, and only the datamodule (whose loader workers build training
batches) builds graphs beside it.

Graphs are built on the CPU (the neighbour search runs there) and moved to the model's device and
floating-point type; predictions come back to the states'. Nothing in `step` and `unroll` detaches,
so steps taken with gradients are differentiable in the particles' positions, the shapes' poses and
the physical parameters (control's plans and parameter estimates).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch_geometric.data import Data

from dpi.graph.batched import StructureBatch, build_batch
from dpi.graph.builder import GraphBuilder, RolloutStructure
from dpi.graph.data import NodeType, ParticleGraph
from dpi.graph.neighbors import DEFAULT_BACKEND
from dpi.graph.shapes import contained
from dpi.io.rollouts import Rollout
from dpi.state import FrameState, advance, read_states, shape_state

__all__ = ["LearnedSimulator", "RolloutPrediction", "RolloutStructure", "StepTimer", "StructureBatch", "model_device"]


@dataclass
class StepTimer:
    """Seconds spent building graphs and running the model, over `steps` steps with `relations` in all."""

    graph_seconds: float = 0.0
    model_seconds: float = 0.0
    steps: int = 0
    relations: int = 0


@dataclass
class RolloutPrediction:
    positions: np.ndarray  # (T, N, 3); frames 0..H are the ground truth
    rest_positions: np.ndarray | None  # (T, N, 3) in plastic scenes


def model_device(model: torch.nn.Module) -> tuple[torch.device, torch.dtype]:
    """Where a model's parameters (or, without any, its buffers) live, and their floating-point type."""
    tensor = next(model.parameters(), None)
    if tensor is None:
        tensor = next((b for b in model.buffers() if b.is_floating_point()), torch.zeros(()))
    return tensor.device, tensor.dtype


# A step's next states: the particles' predicted positions (and rest positions) at t + 1.
Prediction = tuple[torch.Tensor, torch.Tensor | None]


class LearnedSimulator:
    """A model with its graph builder: states in, next states out.

    `builder` defaults to one made for the model's scene and graph settings (`model.graph_settings`);
    `neighbor_backend` and `seed` (the roots' clustering) are its settings then.
    """

    def __init__(
        self,
        model: torch.nn.Module,
        builder: GraphBuilder | None = None,
        neighbor_backend: str = DEFAULT_BACKEND,
        seed: int = 0,
    ):
        self.model = model
        self.scene = model.scene
        settings = getattr(model, "graph_settings", {})  # what the model needs built (DPINet.graph_settings)
        self.builder = builder or GraphBuilder(model.scene, neighbor_backend, seed=seed, **settings)
        self.contain = bool(getattr(model, "contain", False))
        faces = [
            [np.nan if f is None else f for f in side]
            for side in (self.scene.boundary_lower, self.scene.boundary_upper)
        ]
        lower, upper = torch.tensor(faces, dtype=torch.float64)
        self.faces = (lower.nan_to_num(nan=-np.inf), upper.nan_to_num(nan=np.inf))

    @property
    def normalizer(self):
        return self.model.normalizer

    # Preprocessing: what is fixed over a rollout, and the graphs of states ---------------------------

    def structure(self, rollout: Rollout, where: str = "rollout") -> RolloutStructure:
        """A rollout's objects and roots, from its first frame."""
        first = rollout.positions[0]
        return self.builder.structure(
            first, rollout.material, rollout.instance, rollout.clusters, rollout.shape_half_extents, where
        )

    def physical_params(self, attrs: dict, where: str = "rollout") -> torch.Tensor:
        """The scene's physical parameters of a rollout, scaled to [0, 1]. Shapes: (1, P)."""
        return self.builder.physical_params(attrs, where)

    def graph(
        self,
        structures: StructureBatch | Sequence[RolloutStructure],
        states: Sequence[FrameState],
        params: torch.Tensor,
        targets: Sequence[FrameState] | None = None,
        **graph_attrs,
    ) -> ParticleGraph:
        """The graphs of K states (state c of structure c) as one batch, with the states at t + 1 as
        training targets where given. Shapes: params (K, P)."""
        batch = structures if isinstance(structures, StructureBatch) else StructureBatch.of(structures)
        return build_batch(self.builder, batch, states, params, targets, **graph_attrs)

    # The learned core and postprocessing ----------------------------------------------------------

    def training_targets(self, graph: ParticleGraph) -> torch.Tensor:
        """What the model is trained to output: the normalised velocities from t to t + 1 of the
        particle nodes ([rest, actual] in plastic scenes). Shapes: -> (P, 6 if plastic else 3)."""
        particles = graph.node_type == NodeType.PARTICLE
        dt, norm = self.scene.dt, self.normalizer
        actual = norm.normalize("velocity", (graph.target_pos[particles] - graph.pos[particles]) / dt)
        if not self.scene.has_plastic:
            return actual
        rest = (graph.target_rest_pos[particles] - graph.rest_pos[particles]) / dt
        return torch.cat([norm.normalize("rest_velocity", rest), actual], 1)

    def predict(self, graph: Data, like: torch.Tensor) -> Prediction:
        """The model on a graph built at t, integrated to the particles' positions (and rest positions)
        at t + 1, on the device and in the type of `like`. Shapes: -> (P, 3), (P, 3) | None."""
        device, dtype = model_device(self.model)
        graph = graph.to(device)
        for key, value in graph.items():
            if torch.is_tensor(value) and value.is_floating_point() and value.dtype != dtype:
                graph[key] = value.to(dtype)
        velocity = self.model(graph)
        particles = graph.node_type == NodeType.PARTICLE
        dt, norm = self.scene.dt, self.normalizer
        back = {"device": like.device, "dtype": like.dtype}
        actual = graph.pos[particles] + norm.denormalize("velocity", velocity[:, -3:]) * dt
        if not self.scene.has_plastic:
            return actual.to(**back), None
        rest = graph.rest_pos[particles] + norm.denormalize("rest_velocity", velocity[:, :3]) * dt
        return actual.to(**back), rest.to(**back)

    def contained(self, positions: torch.Tensor, shapes: FrameState, structure: RolloutStructure) -> torch.Tensor:
        """Predicted positions at t + 1 kept inside the container at t + 1 (`dpi.graph.shapes.contained`):
        its walls where the env's shapes make one (`env.container`), and the static faces; unchanged
        unless the model asks for it. Shapes: (N, 3) -> (N, 3)."""
        if not self.contain:
            return positions
        lower, upper = (f.to(positions) for f in self.faces)
        walls = (shapes.shape_positions, shapes.shape_quats, structure.half_extents)
        if not self.scene.container:
            walls = tuple(w[:0] for w in walls)
        return contained(positions, *(w.to(positions) for w in walls), lower, upper)

    def step(
        self,
        structures: StructureBatch,
        states: Sequence[FrameState],
        params: torch.Tensor,
        timer: StepTimer | None = None,
    ) -> list[Prediction]:
        """One step of K states (state c of structure c) in one batch: each rollout's positions (and
        rest positions) at t + 1. `timer` gets the graph's and the model's time apart, and K steps.
        Shapes: params (K, P) -> K of ((N_c, 3), (N_c, 3) | None)."""
        started = time.perf_counter()
        graph = self.graph(structures, states, params)
        built = time.perf_counter()
        actual, rest = self.predict(graph, like=states[0].positions)
        counts = [x.num_particles for x in structures.structures]
        parts = list(zip(actual.split(counts), rest.split(counts) if rest is not None else [None] * len(counts)))
        if timer is not None:
            timer.graph_seconds += built - started
            timer.model_seconds += time.perf_counter() - built
            timer.relations += graph.edge_index.shape[1]
            timer.steps += len(states)
        return parts

    def unroll(
        self,
        structures: Sequence[RolloutStructure],
        states: Sequence[FrameState],
        params: torch.Tensor,
        steps: Sequence[int],
        shapes_at: Callable[[int, int], FrameState],
        on_step: Callable[[int, list[int], list[Prediction]], None] | None = None,
        stop_diverged: bool = False,
        timer: StepTimer | None = None,
    ) -> list[FrameState]:
        """The states of K rollouts after `steps[c]` steps of rollout c, all that are still running
        stepped in one batch; the model's own predictions feed the next step. `shapes_at(c, k)`: the
        kinematic shapes of rollout c after its k-th step (they follow a script or the truth).
        `on_step(k, rollouts, predictions)` sees each step's predictions (`contained`). Where `stop_diverged`, a
        rollout whose prediction is not finite stops there (its state stays the last finite one, and
        `on_step` still sees that prediction). Shapes: params (K, P)."""
        states = list(states)
        stopped = [False] * len(states)
        together: tuple[list[int], StructureBatch] | None = None
        for k in range(max(steps, default=0)):
            active = [c for c in range(len(states)) if k < steps[c] and not stopped[c]]
            if not active:
                break
            if together is None or together[0] != active:  # changes only as rollouts end
                together = (active, StructureBatch.of([structures[c] for c in active]))
            chosen = params if len(active) == len(states) else params[active]
            predictions = self.step(together[1], [states[c] for c in active], chosen, timer)
            for i, (c, (actual, rest)) in enumerate(zip(active, predictions)):
                if stop_diverged and not bool(torch.isfinite(actual).all()):
                    stopped[c] = True
                    if timer is not None:
                        timer.steps -= 1  # a diverged step is not counted
                    continue
                shapes = shapes_at(c, k + 1)
                actual = self.contained(actual, shapes, structures[c])
                predictions[i] = (actual, rest)
                states[c] = advance(states[c], actual, rest, shapes, self.scene.dt)
            if on_step is not None:
                on_step(k, active, predictions)
        return states

    # Rollouts -----------------------------------------------------------------------------------

    def first_state(self, rollout: Rollout) -> FrameState:
        """The state at frame H, where an open-loop rollout starts."""
        scene = self.scene
        return read_states(rollout, scene.history, scene.history, scene.dt, scene.has_plastic)[0]

    @torch.no_grad()
    def rollout(
        self, rollouts: Sequence[Rollout], where: Sequence[str] | None = None, timer: StepTimer | None = None
    ) -> list[RolloutPrediction]:
        """Open-loop rollouts: frames H+1..T-1 of each predicted from its first H+1 ground-truth frames,
        kinematic shapes following the truth; all rollouts still running advance in one batch.

        A rollout that diverges (a predicted position not finite) ends there: its remaining frames are
        +inf, so its errors are infinite rather than the rollout failing."""
        was_training = self.model.training
        self.model.eval()
        scene = self.scene
        h, dt = scene.history, scene.dt
        where = list(where) if where is not None else [f"rollout {i}" for i in range(len(rollouts))]
        structures = [self.structure(r, label) for r, label in zip(rollouts, where)]
        params = torch.cat([self.physical_params(r.attrs, label) for r, label in zip(rollouts, where)])
        positions = [torch.from_numpy(r.positions).clone() for r in rollouts]
        rest = [torch.from_numpy(r.rest_positions).clone() if scene.has_plastic else None for r in rollouts]

        def record(k: int, active: list[int], predictions: list[Prediction]) -> None:
            frame = h + k + 1
            for c, (actual, rest_next) in zip(active, predictions):
                if bool(torch.isfinite(actual).all()):
                    positions[c][frame] = actual
                    if rest[c] is not None:
                        rest[c][frame] = rest_next
                else:
                    positions[c][frame:] = float("inf")
                    if rest[c] is not None:
                        rest[c][frame:] = float("inf")

        self.unroll(
            structures,
            [self.first_state(r) for r in rollouts],
            params,
            [r.num_frames - 1 - h for r in rollouts],
            lambda c, k: shape_state(rollouts[c], h + k, h, dt),
            on_step=record,
            stop_diverged=True,
            timer=timer,
        )
        self.model.train(was_training)
        return [RolloutPrediction(p.numpy(), None if r is None else r.numpy()) for p, r in zip(positions, rest)]
