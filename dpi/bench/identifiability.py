"""What RiceGrip grips tell about the physical parameters, in the simulator and to a learned model:
whether online identification (control's `rs_to_id`) can find them.

`episode_errors`: per episode (seeds 100+k) a fresh cuboid with random parameters and one random grip
from control's sampler, run in the simulator. Then each parameter alone is set to points spread over
its range (the others at their truth), and three errors are measured at each point (a parameter the
model does not read, such as RiceGrip's fixed plastic threshold, changes the simulator only):

- simulator: the mean distance of the particles' ends from those of the run with the true parameters;
- model rollout: the MSE of the model's rollout over the grip against the simulator's true end;
- model one step: the MSE of the next frame, predicted from each of the simulator's frames of the
  grip from frame H on (the training loss, actual and rest positions: what `rs_to_id` descends on).

`estimator_errors`: rs_to_id's estimator alone over three grips (seeds 1000+k), from the last grip's
steps (as rs_to_id estimates) and from every step executed so far.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from dpi.bench.markdown import table
from dpi.control.methods import ExecutedSteps, Planner, PlanSettings
from dpi.control.plan_rollout import rollout_plans
from dpi.control.scenes import GripControl
from dpi.errors import UserError
from dpi.sim.scenes import ricegrip
from dpi.simulator import LearnedSimulator
from tasks.checkpoints import load_task

NO_EFFECT = 1e-4  # m: a parameter that moves the simulator's end less than this has no effect on it


@dataclass
class Errors:
    """One parameter on one episode: each measure's error at each point of the range."""

    truth: float  # fraction of the range
    simulator: np.ndarray  # (V,) mean distance of the ends (m)
    rollout: np.ndarray  # (V,) MSE
    one_step: np.ndarray  # (V,) MSE


def grip_planner(checkpoint: Path, grips: int) -> tuple:
    """A RiceGrip checkpoint's env config and a Planner for `grips` consecutive grips with its model."""
    task = load_task(checkpoint)
    env = OmegaConf.create(dict(task.hparams.env))
    if env.name != "ricegrip":
        raise UserError(f"--checkpoint {checkpoint}: a {env.name} checkpoint; this measures RiceGrip")
    return env, Planner(LearnedSimulator(task.model), GripControl(env, grips=grips), PlanSettings())


def episode_errors(k: int, env, planner: Planner, points: np.ndarray) -> list[Errors]:
    simulator, control = planner.simulator, planner.control
    history = simulator.scene.history
    rng = np.random.default_rng(100 + k)
    start = control.start(rng)
    plan = control.sample(start, rng, 1)[0]
    run = start.copy()
    control.execute_steps(run, plan, control.steps_left(run))
    structure, truth = planner.structure(run), planner.true_params(run)
    end = torch.from_numpy(run.x).float()
    window, rest_window = run.window(history, at=0)
    shapes, quats = run.shape_window(history, at=0, until=len(run.positions) - 1)
    executed = ExecutedSteps.of(run, simulator, structure, since=0)
    read = [name for name, _, _ in simulator.scene.physical_params]
    out = []
    for name in ricegrip.PLASTIC_PARAMS:
        low, high = (float(v) for v in env.physical_params.get(name, ricegrip.FLEX_THRESHOLD_RANGE.get(name)))
        moved, rollout, one_step = [], [], []
        for point in points:
            setup = copy.deepcopy(start.setup)
            setup.params = {**start.setup.params, name: low + point * (high - low)}
            branch = start.copy()
            branch.solver = ricegrip.solver(env, setup, 1.0, "numba")
            control.execute_steps(branch, plan, control.steps_left(branch))
            moved.append(float(np.linalg.norm(branch.x - run.x, axis=1).mean()))
            params = truth.clone()
            if name in read:
                params[0, read.index(name)] = float(point)
            with torch.no_grad():
                final = rollout_plans(simulator, structure, window, rest_window, shapes[None], quats[None], params)
                one_step.append(float(executed.error(simulator, params)))
            rollout.append(float(((final[0] - end) ** 2).sum(-1).mean()))
        at = (float(start.attrs[name]) - low) / (high - low)
        out.append(Errors(at, *(np.asarray(e) for e in (moved, rollout, one_step))))
    return out


def miss(runs: list[Errors], points: np.ndarray, measure: str) -> float:
    """Mean distance over episodes from the truth to the point where `measure` is smallest."""
    return float(np.mean([abs(points[int(np.argmin(getattr(e, measure)))] - e.truth) for e in runs]))


def identifiability_table(per_episode: list[list[Errors]], points: np.ndarray) -> list[str]:
    """Per parameter: the largest change it makes to the simulator's end; how far each measure's point
    of smallest error lies from the truth (fractions of the range, mean over episodes) beside the
    starting guess's (the middle of the range); how much the one-step error changes over the range."""
    header = [
        "parameter",
        "largest change of the simulator's end (m)",
        "estimate error: simulator",
        "model rollout",
        "model one step",
        "middle of the range",
        "one-step error's change over the range",
        "episodes",
    ]
    rows = []
    for i, name in enumerate(ricegrip.PLASTIC_PARAMS):
        runs = [errors[i] for errors in per_episode]
        change = max(float(e.simulator.max()) for e in runs)
        guess = float(np.mean([abs(0.5 - e.truth) for e in runs]))
        found = [miss(runs, points, m) for m in ("simulator", "rollout", "one_step")]
        # a parameter that does not move the simulator's end has no point of smallest simulator error
        simulator = f"{found[0]:.2f}" if change >= NO_EFFECT else "no effect"
        spread = float(np.mean([e.one_step.max() / e.one_step.min() - 1 for e in runs]))
        rows.append(
            [name, f"{change:.4f}", simulator, *(f"{m:.2f}" for m in found[1:]), f"{guess:.2f}", f"{spread:.1%}"]
            + [str(len(runs))]
        )
    return table(header, rows)


def estimator_errors(k: int, planner: Planner) -> dict[str, list]:
    """{"guess": [error per parameter], "last": [per grip: ...], "every": [per grip: ...]}: rs_to_id's
    estimate after each grip from that grip's steps and from every step since the start, each run from
    its own previous estimate (the first from the middle of the ranges), in fractions of the range."""
    control = planner.control
    rng = np.random.default_rng(1000 + k)
    episode = control.start(rng)
    plan = control.sample(episode, rng, 1)[0]
    structure, truth = planner.structure(episode), planner.true_params(episode)
    last = every = torch.full_like(truth, 0.5)
    errors = {"guess": (last - truth).abs()[0].tolist(), "last": [], "every": []}
    origin = since = episode.frame + episode.start_frame
    for point in [*control.replan_points(1), control.grips * control.frames - 1]:
        plan = control.execute_steps(episode, plan, point - episode.frame)
        last = planner.estimate(episode, structure, last, since=since)
        every = planner.estimate(episode, structure, every, since=origin)
        since = episode.frame + episode.start_frame
        errors["last"].append((last - truth).abs()[0].tolist())
        errors["every"].append((every - truth).abs()[0].tolist())
    return errors
