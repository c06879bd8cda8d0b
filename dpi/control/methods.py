"""Planning with the learned model (the paper's control section and its Algorithm 1).

- `random`: one plan from the sampler, the floor.
- `rs`: random shooting: `samples` plans, keep the one whose model rollout ends closest to the target.
- `rs_to`: then trajectory optimisation: RMSprop on the plan through the model.
- `rs_to_mpc`: execute the plan up to the next re-planning point in the simulator, observe, optimise
  the rest of the plan from there (warm-started), to the end.
- `rs_to_mpc_guess`: `rs_to_mpc` planned with the starting guess of the physical parameters (the middle
  of their range) throughout: the baseline identification must beat.
- `rs_to_id`: `rs_to_mpc` with the physical parameters unknown: they start at that guess and are
  re-estimated after each executed part, by gradient descent on the model's one-step prediction error
  over the steps the simulator executed (from the simulator's states, as in training). After the last
  part they are estimated once more, for the record only (no plan uses it).

The score is the Chamfer distance between what the simulator made of the plan and the target.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from dpi.control.episode import Episode
from dpi.control.plan_rollout import rollout_plans
from dpi.errors import ConfigError
from dpi.graph.data import ParticleGraph
from dpi.metrics import chamfer_distance
from dpi.simulator import LearnedSimulator
from dpi.state import read_states

METHODS = ("random", "rs", "rs_to", "rs_to_mpc", "rs_to_mpc_guess", "rs_to_id")
GUESSED = ("rs_to_mpc_guess", "rs_to_id")  # methods that start from the guess, not the true parameters


def check_methods(methods: list[str], control) -> None:
    """Raise ConfigError unless `methods` are some of METHODS that the scene's control can run."""
    if not methods or any(m not in METHODS for m in methods):
        raise ConfigError(f"control.methods: expected some of {', '.join(METHODS)}, got {methods}")
    guessed = [m for m in methods if m in GUESSED]
    if guessed and not control.physical_params:
        raise ConfigError(f"control.methods: {', '.join(guessed)} need physical parameters; {control.name} has none")


def identification(estimates: list[dict[str, float]], truth: dict[str, float], ranges) -> dict[str, dict]:
    """Per parameter, how far each estimate (one per executed part) and the starting guess (the middle of
    the range) are from the truth, in fractions of the range. `ranges`: (name, low, high) triples."""
    out = {}
    for name, low, high in ranges:
        span = high - low
        out[name] = {
            "estimate_error": [abs(e[name] - truth[name]) / span for e in estimates],
            "guess_error": abs((low + high) / 2 - truth[name]) / span,
        }
    return out


def mean_identification(per_episode: list[dict]) -> dict:
    """Episodes' `identification` records averaged, part by part."""
    return {
        name: {
            "estimate_error": np.mean([e[name]["estimate_error"] for e in per_episode], axis=0).tolist(),
            "guess_error": float(np.mean([e[name]["guess_error"] for e in per_episode])),
        }
        for name in per_episode[0]
    }


@dataclass
class PlanSettings:
    samples: int = 20  # random shooting's candidates
    iterations: int = 10  # trajectory optimisation's RMSprop steps per (re-)plan
    lr: float = 0.003
    replan_every: int = 10  # frames (FluidShake) or grips (RiceGrip) between re-plans
    id_iterations: int = 10  # parameter estimation's Adam steps after each executed part
    id_lr: float = 0.05
    batch: int = 20  # candidates per model call (one batch of 20 beats one by one on a CPU too: docs/control.md)


@dataclass
class Outcome:
    """One method on one episode."""

    result: np.ndarray  # (N, 3) the simulator's final positions
    chamfer: float
    plan_seconds: float
    model_steps: int  # candidate-steps through the model (forward passes of one candidate's graph)
    sim_steps: int
    params: dict[str, float] = field(default_factory=dict)  # rs_to_id: the estimate its last plan used
    estimates: list[dict[str, float]] = field(default_factory=list)  # rs_to_id: the estimate after each part
    predicted: float | None = None  # the Chamfer distance the model predicted (at the last plan); random: none


@dataclass
class ExecutedSteps:
    """Steps the simulator executed, as training reads them: each step's graph, built from the
    simulator's frames, and the positions (and rest positions) that followed. Which relations exist
    does not depend on the physical parameters, so the graphs are built once, in one batch, and only
    the parameters change between calls of `error`. Shapes: T graphs; (T, N, 3) twice."""

    graph: ParticleGraph
    following: torch.Tensor
    following_rest: torch.Tensor | None

    @classmethod
    def of(cls, episode: Episode, simulator: LearnedSimulator, structure, since: int) -> ExecutedSteps:
        """The steps from recorded frame `since` (at the earliest frame H, where training's states begin)."""
        scene = simulator.scene
        steps = range(max(since, scene.history), len(episode.positions) - 1)
        pairs = [read_states(episode, t, scene.history, scene.dt, scene.has_plastic) for t in steps]
        params = torch.zeros(len(pairs), len(scene.physical_params))  # set by each call of `error`
        graph = simulator.graph([structure] * len(pairs), [now for now, _ in pairs], params)
        rest = torch.stack([after.rest_positions for _, after in pairs]).float() if scene.has_plastic else None
        return cls(graph, torch.stack([after.positions for _, after in pairs]).float(), rest)

    @property
    def steps(self) -> int:
        return self.graph.num_graphs

    def error(self, simulator: LearnedSimulator, params: torch.Tensor) -> torch.Tensor:
        """The model's one-step MSE over the steps under `params` (1, P), all steps in one batch (the
        training loss, actual plus rest positions); differentiable in `params`."""
        self.graph.params = params.expand(self.steps, -1)  # one row per graph, as a collated batch holds them
        actual, rest = simulator.predict(self.graph, like=self.following)
        loss = ((actual.view_as(self.following) - self.following) ** 2).sum(-1).mean()
        if self.following_rest is not None:
            loss = loss + ((rest.view_as(self.following_rest) - self.following_rest) ** 2).sum(-1).mean()
        return loss


class Planner:
    """Plans for one scene's control (`dpi.control.scenes`) with a learned model."""

    def __init__(self, simulator: LearnedSimulator, control, settings: PlanSettings):
        self.simulator, self.control, self.settings = simulator, control, settings
        model = simulator.model.eval()
        self.history = model.scene.history
        self.model_steps = 0
        self._plans: dict = {}
        self._origin: Episode | None = None
        for p in model.parameters():
            p.requires_grad_(False)

    # The model side -----------------------------------------------------------------------------

    def structure(self, episode: Episode):
        return self.simulator.builder.structure(
            episode.positions[0],
            episode.material,
            np.zeros(len(episode.x), np.int64),
            episode.clusters,
            episode.half_extents,
            where="control episode",
        )

    def true_params(self, episode: Episode) -> torch.Tensor:
        """The episode's physical parameters, scaled as the model reads them. Shapes: (1, P)."""
        return self.simulator.physical_params(episode.attrs, where="control episode")

    def final_positions(self, episode: Episode, structure, plans: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
        """The model's prediction of where the particles end under each plan. Shapes: (K, ...) -> (K, N, 3)."""
        window, rest_window = episode.window(self.history)
        shapes, quats = self.control.shape_path(episode, plans, self.history)
        self.model_steps += len(plans) * (shapes.shape[1] - self.history - 1)
        params = params.expand(len(plans), -1)
        size = max(int(self.settings.batch), 1)
        chunks = [
            rollout_plans(
                self.simulator,
                structure,
                window,
                rest_window,
                shapes[i : i + size],
                quats[i : i + size],
                params[i : i + size],
            )
            for i in range(0, len(plans), size)
        ]
        return torch.cat(chunks)

    def losses(self, episode, structure, plans, params, target: torch.Tensor) -> torch.Tensor:
        """Shapes: plans (K, ...) -> (K,) Chamfer distances of the predicted ends to the target."""
        return chamfer_distance(
            self.final_positions(episode, structure, plans, params), target.expand(len(plans), -1, -1)
        )

    # Planning -----------------------------------------------------------------------------------

    def random_shooting(self, episode, structure, rng, params, target) -> tuple[torch.Tensor, float]:
        """The sampled plan the model predicts to end closest to the target, and that distance."""
        plans = self.control.sample(episode, rng, self.settings.samples)
        with torch.no_grad():
            losses = self.losses(episode, structure, plans, params, target)
        best = int(torch.argmin(losses))
        return plans[best], float(losses[best])

    def optimise(self, episode, structure, plan, params, target) -> tuple[torch.Tensor, float]:
        """RMSprop on one plan through the model, in units of the control's `step_scale`, clipped to
        the sampler's plans after each step; the best plan seen (by the model) is kept, with the
        distance to the target the model predicts for it."""
        scale = torch.as_tensor(self.control.step_scale, dtype=plan.dtype)
        scaled = (plan / scale).requires_grad_(True)
        optimiser = torch.optim.RMSprop([scaled], lr=self.settings.lr)
        best, best_loss = plan.detach().clone(), float("inf")
        for step in range(self.settings.iterations + 1):
            current = scaled * scale
            with torch.set_grad_enabled(step < self.settings.iterations):  # the last plan is only scored
                loss = self.losses(episode, structure, current[None], params, target)[0]
            if loss.item() < best_loss:
                best, best_loss = current.detach().clone(), loss.item()
            if step == self.settings.iterations:
                break
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            with torch.no_grad():
                scaled.copy_(self.control.clip(scaled * scale) / scale)
        return best, best_loss

    def estimate(self, episode: Episode, structure, params: torch.Tensor, since: int) -> torch.Tensor:
        """Physical parameters (scaled to [0, 1]) under which the model best predicts the steps the
        simulator executed since recorded frame `since` (ExecutedSteps): Adam from the current
        estimate; the estimate with the smallest error seen is kept. A rollout's error over the whole
        grip pointed further from the truth (docs/control.md). Shapes: (1, P) -> (1, P)."""
        executed = ExecutedSteps.of(episode, self.simulator, structure, since)
        estimate = params.clone().requires_grad_(True)
        optimiser = torch.optim.Adam([estimate], lr=self.settings.id_lr)
        best, best_loss = params.clone(), float("inf")
        for _ in range(self.settings.id_iterations):
            loss = executed.error(self.simulator, estimate)
            self.model_steps += executed.steps
            if loss.item() < best_loss:
                best, best_loss = estimate.detach().clone(), loss.item()
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            with torch.no_grad():
                estimate.clamp_(0.0, 1.0)
        return best

    # Methods ------------------------------------------------------------------------------------

    def run(self, method: str, start: Episode, target: np.ndarray, seed: int) -> Outcome:
        """One method on a copy of the episode's start. `seed` draws the candidates."""
        check_methods([method], self.control)
        if start is not self._origin:  # plans are shared among the methods of one start only
            self._plans, self._origin = {}, start
        episode = start.copy()
        steps_before = episode.sim_steps
        structure = self.structure(episode)
        target_t = torch.from_numpy(target).float()
        params = self.true_params(episode)
        if method in GUESSED:
            params = torch.full_like(params, 0.5)  # unknown: the middle of their range
        stage = {"random": "random", "rs": "rs"}.get(method, "rs_to")
        plan, planning, self.model_steps, predicted = self._open_loop(stage, episode, structure, seed, params, target_t)
        estimates = []
        if method.startswith("rs_to_"):
            identify = method == "rs_to_id"
            seconds, params, last, estimates = self._closed_loop(episode, structure, plan, params, target_t, identify)
            planning += seconds
            predicted = last if last is not None else predicted
        else:
            self.control.execute_steps(episode, plan, self.control.steps_left(episode))
        result = episode.x.astype(np.float32)
        chamfer = float(chamfer_distance(torch.from_numpy(result), target_t))
        estimate = self._named(params) if method == "rs_to_id" else {}
        sim_steps = episode.sim_steps - steps_before
        seconds_per_step = planning / max(sim_steps, 1)
        return Outcome(result, chamfer, seconds_per_step, self.model_steps, sim_steps, estimate, estimates, predicted)

    def _open_loop(self, stage, episode, structure, seed, params, target) -> tuple:
        """The plan made before anything is executed: a sample (`random`), random shooting (`rs`), then
        trajectory optimisation (`rs_to`); -> plan, seconds, model steps, the predicted distance.
        Methods that share a stage on one start, with the same seed and parameters, plan it once
        (`rs_to` goes on from `rs`'s plan)."""
        key = (seed, tuple(params.flatten().tolist()), stage)
        if key not in self._plans:
            rng = np.random.default_rng(seed)
            self.model_steps, began = 0, time.perf_counter()
            if stage == "random":
                plan = self.control.sample(episode, rng, 1)[0]
                self._plans[key] = (plan, 0.0, 0, None)
            elif stage == "rs":
                plan, predicted = self.random_shooting(episode, structure, rng, params, target)
                self._plans[key] = (plan, time.perf_counter() - began, self.model_steps, predicted)
            else:
                plan, seconds, steps, _ = self._open_loop("rs", episode, structure, seed, params, target)
                self.model_steps, began = 0, time.perf_counter()
                plan, predicted = self.optimise(episode, structure, plan, params, target)
                seconds += time.perf_counter() - began
                self._plans[key] = (plan, seconds, steps + self.model_steps, predicted)
        return self._plans[key]

    def _closed_loop(self, episode, structure, plan, params, target, identify: bool) -> tuple:
        """Algorithm 1 from the first plan: execute to the next re-planning point, observe, (estimate
        the parameters,) re-optimise the rest of the plan. -> seconds spent planning, the parameters the
        last plan used, the distance predicted at the last re-plan, and with `identify` the estimate after
        each executed part (the last one made after the plan has run out: reported, not counted as planning)."""
        seconds, since, predicted, estimates = 0.0, episode.frame + episode.start_frame, None, []
        for point in self.control.replan_points(self.settings.replan_every):
            plan = self.control.execute_steps(episode, plan, point - episode.frame)
            began = time.perf_counter()
            if identify:
                params = self.estimate(episode, structure, params, since=since)
                estimates.append(self._named(params))
            since = episode.frame + episode.start_frame
            plan, predicted = self.optimise(episode, structure, plan, params, target)
            seconds += time.perf_counter() - began
        self.control.execute_steps(episode, plan, self.control.steps_left(episode))
        if identify:
            planned_steps = self.model_steps
            estimates.append(self._named(self.estimate(episode, structure, params, since=since)))
            self.model_steps = planned_steps
        return seconds, params, predicted, estimates

    def _named(self, params: torch.Tensor) -> dict[str, float]:
        out = {}
        for (name, low, high), value in zip(self.simulator.scene.physical_params, params[0].tolist()):
            out[name] = low + value * (high - low)
        return out
