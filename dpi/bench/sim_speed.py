"""Simulator throughput: frames per second per scene on one core (single-threaded Numba kernels), and
how long the paper-sized data sets would take at that rate."""

from __future__ import annotations

import time

import numpy as np

from dpi.configs import compose_config
from dpi.sim.scenes import SCENES

PAPER_ROLLOUTS = {"fluidfall": 3000, "boxbath": 3000, "fluidshake": 2000, "ricegrip": 5000}


def measure(env: str, rollouts: int) -> dict:
    """Mean particles and frames per rollout, frames per second and seconds per rollout of `rollouts`
    simulated rollouts (seeds 1..R), after one rollout that compiles or loads the kernels."""
    cfg = compose_config("train", [f"env={env}"])
    SCENES[env].simulate_rollout(cfg.env, np.random.default_rng(0), 1.0, "numba")  # compile / load cache
    frames, particles, started = 0, [], time.perf_counter()
    for seed in range(rollouts):
        rollout = SCENES[env].simulate_rollout(cfg.env, np.random.default_rng(seed + 1), 1.0, "numba")
        frames += rollout.num_frames
        particles.append(rollout.num_particles)
    seconds = time.perf_counter() - started
    return {
        "env": env,
        "particles": int(np.mean(particles)),
        "frames": frames // rollouts,
        "frames_per_s": frames / seconds,
        "seconds_per_rollout": seconds / rollouts,
    }


def row(r: dict) -> list[str]:
    return [
        r["env"],
        str(r["particles"]),
        str(r["frames"]),
        f"{r['frames_per_s']:.0f}",
        f"{r['seconds_per_rollout']:.2f}",
    ]


HEADER = ["env", "particles", "frames per rollout", "frames per second (1 core)", "seconds per rollout"]
