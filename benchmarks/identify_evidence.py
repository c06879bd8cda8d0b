"""rs_to_id's parameter estimator alone, from the last grip's steps (as rs_to_id estimates) against every
step executed so far.

    python benchmarks/identify_evidence.py --checkpoint <ricegrip run>/checkpoints/best.ckpt
                                           [--episodes 10] [--first 0]

Per episode (seeds 1000+k): a fresh cuboid with random parameters, gripped three times (as control's
RiceGrip episodes) by random grips from control's sampler in the simulator. After each grip `Planner.estimate`
runs twice from its own previous estimate (the first from the middle of the ranges): on that grip's
steps, and on every step since the start. Prints per grip the mean absolute error of each estimate
and of the starting guess, per parameter, in fractions of the range (split runs by --first and pool
their lines).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from identifiability import grip_planner  # its sibling script (benchmarks/ is on the path when run)
from tqdm import tqdm

from dpi.control.methods import Planner
from dpi.entry import setup_process


def episode_errors(k: int, planner: Planner) -> dict[str, list[list[float]]]:
    """{"guess": [error per parameter], "last": [per grip: ...], "every": [per grip: ...]}."""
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--first", type=int, default=0, help="the first episode (to split a run)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    setup_process(args.threads)
    _, planner = grip_planner(args.checkpoint, grips=3)
    episodes = range(args.first, args.first + args.episodes)
    runs = [episode_errors(k, planner) for k in tqdm(episodes, "episodes")]
    names = [name for name, _, _ in planner.model.scene.physical_params]
    print(json.dumps({"parameters": names, "guess": np.mean([r["guess"] for r in runs], 0).round(3).tolist()}))
    for grip in range(len(runs[0]["last"])):
        means = {way: np.mean([r[way][grip] for r in runs], 0).round(3).tolist() for way in ("last", "every")}
        print(json.dumps({"after_grip": grip + 1, "episodes": len(runs), **means}))


if __name__ == "__main__":
    main()
