"""Rollouts advanced together against one after another: throughput (rollout steps per second) per
batch size, for trained checkpoints, in one process.

    python benchmarks/batched_rollouts.py --checkpoints <run>/checkpoints/best.ckpt ... [--rollouts 20]
                                          [--steps 30] [--batches 1 5 10 20] [--threads 1 2] [--out docs/X.md]

Each checkpoint's env simulates `--rollouts` fresh scenes (seeds 2000+i, the env's sampler); each is
cut to its first `--steps` steps. Every batch size rolls all of them out (`dpi.rollout.rollout_models`,
`batch` at a time), in interleaved passes (the median of `--repeats` kept), graph building and model
timed apart; at each of `--threads` (speed-ups against one at a time at the same thread count).
*Floor*: the matrix products of each batch's first model step, each timed alone (step_speed.py's
floor), per rollout step; *at most*: one at a time's whole step over that floor, the most a batch that
did only its products could gain. With `--out` the table replaces the `batched_rollouts` section of
that Markdown file.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from step_speed import floor_ms  # its sibling script (benchmarks/ is on the path when run)

from dpi.entry import setup_process
from dpi.graph.builder import GraphBuilder
from dpi.model.flops import step_products
from dpi.provenance import provenance, replace_section
from dpi.rollout import StepTimer, rollout_models
from dpi.sim.scenes import SCENES
from tasks.checkpoints import load_task

CONF = Path(__file__).resolve().parents[1] / "conf"


def fresh_rollouts(env_name: str, count: int, frames: int) -> list:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        env = compose("train", overrides=[f"env={env_name}"]).env
    simulate = SCENES[env_name].simulate_rollout
    return [simulate(env, np.random.default_rng(2000 + i), 1.0, "numba").first_frames(frames) for i in range(count)]


def measure(ckpt: Path, count: int, steps: int, batches: list[int], repeats: int) -> list[dict]:
    model = load_task(ckpt).model
    builder = GraphBuilder(model.scene, **model.graph_settings)
    rollouts = fresh_rollouts(model.scene.name, count, model.scene.history + 1 + steps)
    seconds: dict[int, list[tuple[float, float, float]]] = {b: [] for b in batches}
    for _ in range(repeats + 1):  # the first pass warms up
        for batch in batches:
            timer = StepTimer()
            started = time.perf_counter()
            for first in range(0, count, batch):
                rollout_models(model, builder, rollouts[first : first + batch], model.scene.dt, timer=timer)
            seconds[batch].append((time.perf_counter() - started, timer.graph_seconds, timer.model_seconds))
    rows = []
    for batch in batches:
        total, graph, net = (statistics.median(x) for x in zip(*seconds[batch][1:]))
        floor = first_step_floor(model, builder, rollouts, batch)
        rows.append(
            {
                "env": model.scene.name,
                "batch": batch,
                "steps": count * steps,
                "total": total,
                "graph": graph,
                "model": net,
                "floor_ms": floor,
            }
        )
    base = rows[0]["total"]
    for row in rows:
        row["speedup"] = base / row["total"]
        row["at_most"] = 1000 * base / row["steps"] / row["floor_ms"]
    return rows


def first_step_floor(model: torch.nn.Module, builder: GraphBuilder, rollouts: list, batch: int) -> float:
    """Milliseconds of the products of each batch's first model step, timed alone, per rollout step."""
    graphs = []
    hook = model.register_forward_pre_hook(lambda _, inputs: graphs.append(inputs[0]))
    try:
        for first in range(0, len(rollouts), batch):
            part = [r.first_frames(model.scene.history + 2) for r in rollouts[first : first + batch]]
            rollout_models(model, builder, part, model.scene.dt)
    finally:
        hook.remove()
    with torch.no_grad():
        return sum(floor_ms(step_products(model, graph), torch.device("cpu")) for graph in graphs) / len(rollouts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoints", nargs="+", type=Path, required=True)
    parser.add_argument("--rollouts", type=int, default=20)
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--batches", nargs="+", type=int, default=[1, 5, 10, 20])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", nargs="+", type=int, default=[1])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    lines = [
        "| env | threads | rollouts at once | rollout steps per s | graph ms per step | model ms per step "
        "| floor ms per step | vs one at a time | at most |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    print("\n".join(lines), flush=True)
    for threads in args.threads:
        setup_process(threads)
        for ckpt in args.checkpoints:
            for r in measure(ckpt, args.rollouts, args.steps, args.batches, args.repeats):
                per_step = [1000 * r[part] / r["steps"] for part in ("graph", "model")]
                line = (
                    f"| {r['env']} | {threads} | {r['batch']} | {r['steps'] / r['total']:.0f} | "
                    f"{per_step[0]:.2f} | {per_step[1]:.2f} | {r['floor_ms']:.2f} | {r['speedup']:.2f}x | "
                    f"{r['at_most']:.2f}x |"
                )
                lines.append(line)
                print(line, flush=True)
    if args.out:
        counts = [str(t) for t in args.threads]
        command = (
            f"python benchmarks/batched_rollouts.py --checkpoints <checkpoints> --rollouts {args.rollouts} "
            f"--steps {args.steps} --batches {' '.join(map(str, args.batches))} --repeats {args.repeats} "
            f"--threads {' '.join(counts)}"
        )
        made_by = provenance(command, " and ".join(counts))
        replace_section(args.out, "batched_rollouts", made_by + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    main()
