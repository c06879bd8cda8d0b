"""What one RiceGrip grip tells about the physical parameters, in the simulator and to a learned model:
whether online identification (control's `rs_to_id`) can find them.

    python benchmarks/identifiability.py --checkpoint <ricegrip run>/checkpoints/best.ckpt
                                         [--episodes 6] [--values 9] [--out docs/control.md]

Per episode (seeds 100+k): a fresh cuboid with random parameters and one random grip from control's
sampler, run in the simulator. Then each parameter alone is set to `--values` points spread over its
range (the others at their truth), and three errors are measured at each point:

- simulator: the mean distance of the particles' ends from those of the run with the true parameters;
- model rollout: the MSE of the model's rollout over the grip against the simulator's true end;
- model one step: the MSE of the next frame, predicted from each of the simulator's frames of the
  grip from frame H on (the training loss, actual and rest positions: what `rs_to_id` descends on).

The table gives, per parameter, the largest change the parameter makes to the simulator's end, and how
far the point of smallest error lies from the truth (fractions of the range, mean over episodes) for
each measure, beside the starting guess's error (the middle of the range), and by how much the
one-step error changes over the range (largest / smallest - 1, mean over episodes). With `--out` it replaces
the `identifiability` section of that Markdown file.
"""

from __future__ import annotations

import argparse
import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from dpi.control.methods import ExecutedSteps, Planner, PlanSettings
from dpi.control.plan_rollout import rollout_plans
from dpi.control.scenes import GripControl
from dpi.entry import setup_process
from dpi.graph.builder import GraphBuilder
from dpi.provenance import provenance, replace_section
from dpi.sim.scenes import ricegrip
from tasks.checkpoints import load_task

NO_EFFECT = 1e-4  # m: a parameter that moves the simulator's end less than this has no effect on it


@dataclass
class Errors:
    """One parameter on one episode: each measure's error at each point of the range."""

    truth: float  # fraction of the range
    simulator: np.ndarray  # (V,) mean distance of the ends (m)
    rollout: np.ndarray  # (V,) MSE
    one_step: np.ndarray  # (V,) MSE


def episode_errors(k: int, env, planner: Planner, points: np.ndarray) -> list[Errors]:
    model, builder, control = planner.model, planner.builder, planner.control
    history = model.scene.history
    rng = np.random.default_rng(100 + k)
    start = control.start(rng)
    plan = control.sample(start, rng, 1)[0]
    run = start.copy()
    control.execute_steps(run, plan, control.steps_left(run))
    structure, truth = planner.structure(run), planner.true_params(run)
    end = torch.from_numpy(run.x).float()
    window, rest_window = run.window(history, at=0)
    shapes, quats = run.shape_window(history, at=0, until=len(run.positions) - 1)
    executed = ExecutedSteps.of(run, builder, structure, since=0)
    out = []
    for i, name in enumerate(ricegrip.PLASTIC_PARAMS):
        low, high = (float(v) for v in env.randomization[name])
        simulator, rollout, one_step = [], [], []
        for point in points:
            setup = copy.deepcopy(start.setup)
            setup.params = {**start.setup.params, name: low + point * (high - low)}
            branch = start.copy()
            branch.solver = ricegrip.solver(env, setup, 1.0, "numba")
            control.execute_steps(branch, plan, control.steps_left(branch))
            simulator.append(float(np.linalg.norm(branch.x - run.x, axis=1).mean()))
            params = truth.clone()
            params[0, i] = float(point)
            with torch.no_grad():
                final = rollout_plans(model, builder, structure, window, rest_window, shapes[None], quats[None], params)
                one_step.append(float(executed.error(model, params)))
            rollout.append(float(((final[0] - end) ** 2).sum(-1).mean()))
        out.append(Errors(float(truth[0, i]), *(np.asarray(e) for e in (simulator, rollout, one_step))))
    return out


def miss(runs: list[Errors], points: np.ndarray, measure: str) -> float:
    """Mean distance over episodes from the truth to the point where `measure` is smallest."""
    return float(np.mean([abs(points[int(np.argmin(getattr(e, measure)))] - e.truth) for e in runs]))


def table(per_episode: list[list[Errors]], points: np.ndarray) -> list[str]:
    lines = [
        "| parameter | largest change of the simulator's end (m) | estimate error: simulator | model rollout | "
        "model one step | middle of the range | one-step error's change over the range | episodes |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for i, name in enumerate(ricegrip.PLASTIC_PARAMS):
        runs = [errors[i] for errors in per_episode]
        change = max(float(e.simulator.max()) for e in runs)

        guess = float(np.mean([abs(0.5 - e.truth) for e in runs]))
        found = [miss(runs, points, m) for m in ("simulator", "rollout", "one_step")]
        # a parameter that does not move the simulator's end has no point of smallest simulator error
        simulator = f"{found[0]:.2f}" if change >= NO_EFFECT else "no effect"
        spread = float(np.mean([e.one_step.max() / e.one_step.min() - 1 for e in runs]))
        cells = [f"{change:.4f}", simulator, *(f"{m:.2f}" for m in found[1:]), f"{guess:.2f}", f"{spread:.1%}"]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {len(runs)} |")
    return lines


def grip_planner(checkpoint: Path, grips: int):
    """A RiceGrip checkpoint's env config and a Planner for `grips` consecutive grips with its model."""
    task = load_task(checkpoint)
    env = OmegaConf.create(dict(task.hparams.env))
    if env.name != "ricegrip":
        raise SystemExit(f"--checkpoint {checkpoint}: a {env.name} checkpoint; this measures RiceGrip")
    model = task.model
    control = GripControl(env, grips=grips)
    return env, Planner(model, GraphBuilder(model.scene, **model.graph_settings), control, PlanSettings())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--values", type=int, default=9, help="points over each parameter's range")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    setup_process(args.threads)
    env, planner = grip_planner(args.checkpoint, grips=1)
    points = np.linspace(0.0, 1.0, args.values)
    per_episode = [episode_errors(k, env, planner, points) for k in tqdm(range(args.episodes), "episodes")]
    command = (
        f"python benchmarks/identifiability.py --checkpoint <checkpoint> --episodes {args.episodes} "
        f"--values {args.values}"
    )
    text = "\n".join([provenance(command, args.threads), "", *table(per_episode, points)])
    print(text)
    if args.out:
        replace_section(args.out, "identifiability", text)


if __name__ == "__main__":
    main()
