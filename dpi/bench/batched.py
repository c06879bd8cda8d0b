"""Rollouts advanced together against one after another: throughput (rollout steps per second) per
batch size, for a trained model, in one process.

The model's env simulates fresh scenes (seeds 2000+i, the env's sampler), each cut to its first steps.
Every batch size rolls all of them out (`LearnedSimulator.rollout`, `batch` at a time) in interleaved
passes (the median kept), graph building and model timed apart. *Floor*: the matrix products of each
batch's first model step, each timed alone (`dpi.bench.steps.floor_ms`), per rollout step; *at most*:
one at a time's whole step over that floor, the most a batch that did only its products could gain.
"""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch

from dpi.bench.markdown import table
from dpi.bench.steps import floor_ms
from dpi.configs import compose_config
from dpi.model.flops import step_products
from dpi.sim.scenes import SCENES
from dpi.simulator import LearnedSimulator, StepTimer


def fresh_rollouts(env_name: str, count: int, frames: int) -> list:
    """`count` simulated rollouts of an env (seeds 2000+i), each cut to its first `frames` frames."""
    env = compose_config("train", [f"env={env_name}"]).env
    simulate = SCENES[env_name].simulate_rollout
    return [simulate(env, np.random.default_rng(2000 + i), 1.0, "numba").first_frames(frames) for i in range(count)]


def measure(simulator: LearnedSimulator, rollouts: list, batches: list[int], repeats: int) -> list[dict]:
    """Per batch size: seconds in all, in graph building and in the model, and the floor per step."""
    steps = sum(r.num_frames - 1 - simulator.scene.history for r in rollouts)
    seconds: dict[int, list[tuple[float, float, float]]] = {b: [] for b in batches}
    for _ in range(repeats + 1):  # the first pass warms up
        for batch in batches:
            timer = StepTimer()
            started = time.perf_counter()
            for first in range(0, len(rollouts), batch):
                simulator.rollout(rollouts[first : first + batch], timer=timer)
            seconds[batch].append((time.perf_counter() - started, timer.graph_seconds, timer.model_seconds))
    rows = []
    for batch in batches:
        total, graph, model = (statistics.median(x) for x in zip(*seconds[batch][1:]))
        rows.append(
            {
                "env": simulator.scene.name,
                "batch": batch,
                "steps": steps,
                "total": total,
                "graph": graph,
                "model": model,
                "floor_ms": first_step_floor(simulator, rollouts, batch),
            }
        )
    base = rows[0]["total"]
    for row in rows:
        row["speedup"] = base / row["total"]
        row["at_most"] = 1000 * base / row["steps"] / row["floor_ms"]
    return rows


def first_step_floor(simulator: LearnedSimulator, rollouts: list, batch: int) -> float:
    """Milliseconds of the products of each batch's first model step, timed alone, per rollout step."""
    model, graphs = simulator.model, []
    hook = model.register_forward_pre_hook(lambda _, inputs: graphs.append(inputs[0]))
    try:
        for first in range(0, len(rollouts), batch):
            part = [r.first_frames(simulator.scene.history + 2) for r in rollouts[first : first + batch]]
            simulator.rollout(part)
    finally:
        hook.remove()
    with torch.no_grad():
        return sum(floor_ms(step_products(model, graph), torch.device("cpu")) for graph in graphs) / len(rollouts)


HEADER = [
    "env",
    "threads",
    "rollouts at once",
    "rollout steps per s",
    "graph ms per step",
    "model ms per step",
    "floor ms per step",
    "vs one at a time",
    "at most",
]


def row(r: dict, threads: int) -> list[str]:
    per_step = [1000 * r[part] / r["steps"] for part in ("graph", "model")]
    return [
        r["env"],
        str(threads),
        str(r["batch"]),
        f"{r['steps'] / r['total']:.0f}",
        f"{per_step[0]:.2f}",
        f"{per_step[1]:.2f}",
        f"{r['floor_ms']:.2f}",
        f"{r['speedup']:.2f}x",
        f"{r['at_most']:.2f}x",
    ]


def batch_table(rows: list[list[str]]) -> list[str]:
    return table(HEADER, rows)
