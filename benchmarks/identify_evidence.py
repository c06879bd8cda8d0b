"""rs_to_id's parameter estimator alone, from the last grip's steps (as rs_to_id estimates) against every
step executed so far (dpi.bench.identifiability.estimator_errors).

    python benchmarks/identify_evidence.py --checkpoint <ricegrip ckpt> [--episodes 10] [--first 0]

Prints per grip the mean absolute error of each estimate and of the starting guess, per parameter, in
fractions of the range (split runs by --first and pool their lines).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dpi.bench.identifiability import estimator_errors, grip_planner
from dpi.entry import setup_process
from dpi.errors import exit_on_user_error


@exit_on_user_error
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
    runs = [estimator_errors(k, planner) for k in tqdm(episodes, "episodes")]
    names = [name for name, _, _ in planner.simulator.scene.physical_params]
    print(json.dumps({"parameters": names, "guess": np.mean([r["guess"] for r in runs], 0).round(3).tolist()}))
    for grip in range(len(runs[0]["last"])):
        means = {way: np.mean([r[way][grip] for r in runs], 0).round(3).tolist() for way in ("last", "every")}
        print(json.dumps({"after_grip": grip + 1, "episodes": len(runs), **means}))


if __name__ == "__main__":
    main()
