"""Rollouts advanced together against one after another: rollout steps per second per batch size, for
trained checkpoints, in one process (dpi/bench/batched.py says how each column is measured).

    python benchmarks/batched_rollouts.py --checkpoints <ckpt> ... [--rollouts 20] [--steps 30]
        [--batches 1 5 10 20] [--threads 1 2] [--out docs/speed.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.batched import batch_table, fresh_rollouts, measure, row
from dpi.entry import setup_process
from dpi.provenance import provenance, replace_section
from dpi.simulator import LearnedSimulator
from tasks.checkpoints import load_task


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
    print("\n".join(batch_table([])), flush=True)
    rows = []
    for threads in args.threads:
        setup_process(threads)
        for ckpt in args.checkpoints:
            simulator = LearnedSimulator(load_task(ckpt).model)
            frames = simulator.scene.history + 1 + args.steps
            rollouts = fresh_rollouts(simulator.scene.name, args.rollouts, frames)
            for r in measure(simulator, rollouts, args.batches, args.repeats):
                rows.append(row(r, threads))
                print("| " + " | ".join(rows[-1]) + " |", flush=True)
    if args.out:
        counts = [str(t) for t in args.threads]
        command = (
            f"python benchmarks/batched_rollouts.py --checkpoints <checkpoints> --rollouts {args.rollouts} "
            f"--steps {args.steps} --batches {' '.join(map(str, args.batches))} --repeats {args.repeats} "
            f"--threads {' '.join(counts)}"
        )
        made_by = provenance(command, " and ".join(counts))
        replace_section(args.out, "batched_rollouts", made_by + "\n\n" + "\n".join(batch_table(rows)))


if __name__ == "__main__":
    main()
