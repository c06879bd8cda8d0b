"""Training throughput of the CPU recipes: steps and samples per second per batch size and loader
workers, and where a step's time goes (dpi/bench/training.py says how each phase is timed).

    python benchmarks/train_speed.py --data <data dir> [--envs ricegrip boxbath] [--batches 1 4 8 16]
        [--workers 0 1] [--steps 30] [--threads 1] [--out docs/speed.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.training import measure, row, throughput_table
from dpi.entry import setup_process
from dpi.provenance import provenance, replace_section, shown_command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--envs", nargs="+", default=["ricegrip", "boxbath"])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 4, 8, 16])
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1], help="the train loader's num_workers")
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, help="a Markdown file whose train_speed section to rewrite")
    args = parser.parse_args()
    setup_process(args.threads)
    print("\n".join(throughput_table([])), flush=True)
    results = []
    for env in args.envs:
        for batch, workers in [(b, w) for b in args.batches for w in args.workers]:
            results.append(measure(env, args.data, batch, workers, args.steps))
            print("| " + " | ".join(row(results[-1])) + " |", flush=True)
    if args.out:
        command = shown_command("benchmarks/train_speed.py", {"--data": "<data dir>"})
        body = provenance(command, args.threads) + "\n\n" + "\n".join(throughput_table(results))
        replace_section(args.out, "train_speed", body)


if __name__ == "__main__":
    main()
