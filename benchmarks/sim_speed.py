"""Simulator throughput: frames per second per scene on one core (single-threaded Numba kernels).

    python benchmarks/sim_speed.py [--rollouts 3] [--envs ...]

Prints a Markdown table, and the time the paper-sized data sets (3000 FluidFall, 3000 BoxBath,
2000 FluidShake, 5000 RiceGrip rollouts) would take on this machine's cores at that rate.
"""

from __future__ import annotations

import argparse
import os

from dpi.bench.markdown import table
from dpi.bench.sim_speed import HEADER, PAPER_ROLLOUTS, measure, row
from dpi.sim.scenes import SCENES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=3)
    parser.add_argument("--envs", nargs="+", default=list(SCENES))
    args = parser.parse_args()
    print("\n".join(table(HEADER, [])), flush=True)
    total_seconds = 0.0
    for env in args.envs:
        r = measure(env, args.rollouts)
        total_seconds += r["seconds_per_rollout"] * PAPER_ROLLOUTS[env]
        print("| " + " | ".join(row(r)) + " |", flush=True)
    cores = os.cpu_count() or 1
    sizes = ", ".join(f"{k} {v}" for k, v in PAPER_ROLLOUTS.items() if k in args.envs)
    minutes = total_seconds / 60
    print(
        f"\npaper-sized data sets ({sizes}): {minutes:.1f} core-minutes, {minutes / cores:.1f} minutes on {cores} cores"
    )


if __name__ == "__main__":
    main()
