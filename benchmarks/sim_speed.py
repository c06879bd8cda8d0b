"""Simulator throughput: frames per second per scene on one core (single-threaded Numba kernels).

    python benchmarks/sim_speed.py [--rollouts 3] [--envs ...]

Prints a Markdown table, and the time the paper-sized data sets (3000 FluidFall, 3000 BoxBath,
2000 FluidShake, 5000 RiceGrip rollouts) would take on this machine's cores at that rate.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from hydra import compose, initialize_config_dir

from dpi.sim.scenes import SCENES

CONF = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "conf")
PAPER_ROLLOUTS = {"fluidfall": 3000, "boxbath": 3000, "fluidshake": 2000, "ricegrip": 5000}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rollouts", type=int, default=3)
    parser.add_argument("--envs", nargs="+", default=list(SCENES))
    args = parser.parse_args()
    print("| env | particles | frames per rollout | frames per second (1 core) | seconds per rollout |")
    print("| --- | ---: | ---: | ---: | ---: |")
    total_seconds = 0.0
    for env in args.envs:
        with initialize_config_dir(config_dir=os.path.abspath(CONF), version_base="1.3"):
            cfg = compose("train", overrides=[f"env={env}"])
        SCENES[env].simulate_rollout(cfg.env, np.random.default_rng(0), 1.0, "numba")  # compile / load cache
        frames, particles, started = 0, [], time.perf_counter()
        for seed in range(args.rollouts):
            rollout = SCENES[env].simulate_rollout(cfg.env, np.random.default_rng(seed + 1), 1.0, "numba")
            frames += rollout.num_frames
            particles.append(rollout.num_particles)
        seconds = time.perf_counter() - started
        per_rollout = seconds / args.rollouts
        total_seconds += per_rollout * PAPER_ROLLOUTS[env]
        print(
            f"| {env} | {int(np.mean(particles))} | {frames // args.rollouts} | {frames / seconds:.0f} | "
            f"{per_rollout:.2f} |",
            flush=True,
        )
    cores = os.cpu_count() or 1
    print(
        f"\npaper-sized data sets ({', '.join(f'{k} {v}' for k, v in PAPER_ROLLOUTS.items() if k in args.envs)}): "
        f"{total_seconds / 60:.1f} core-minutes, {total_seconds / 60 / cores:.1f} minutes on {cores} cores"
    )


if __name__ == "__main__":
    main()
