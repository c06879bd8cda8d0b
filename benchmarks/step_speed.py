"""Milliseconds per forward step (graph build and model apart) on rollout files, per env and model,
against the floor of this machine (dpi/bench/steps.py says how each column is measured).

    python benchmarks/step_speed.py --data <data dir> [--envs fluidfall boxbath ...] [--threads 1 2]
        [--preset paper|recipe] [--model-args effect=200 ...] [--steps 20] [--out docs/speed.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml

from dpi.bench.steps import measure, row, step_table
from dpi.entry import setup_process
from dpi.graph.neighbors import DEFAULT_BACKEND
from dpi.provenance import provenance, replace_section, shown_command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--envs", nargs="+", default=["fluidfall", "boxbath", "fluidshake", "ricegrip"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--backend", default=DEFAULT_BACKEND)
    parser.add_argument("--device", default="cpu", help="where the models run (cpu, cuda)")
    parser.add_argument("--preset", choices=("paper", "recipe"), default="paper")
    parser.add_argument("--out", type=Path, help="a Markdown file whose step_speed section to rewrite")
    parser.add_argument("--model-args", nargs="*", default=[], help="key=value model settings")
    args = parser.parse_args()
    model_args = {k: yaml.safe_load(v) for k, v in (a.split("=", 1) for a in args.model_args)}
    print(f"model settings: {model_args or 'defaults'}")
    print("\n".join(step_table([])), flush=True)
    results = []
    for threads in args.threads:
        setup_process(threads)
        for env in args.envs:
            results.append(measure(env, args.data, args.preset, model_args, args.steps, args.backend, args.device))
            print("| " + " | ".join(row(results[-1])) + " |", flush=True)
    if args.out:
        command = shown_command("benchmarks/step_speed.py", {"--data": "<imported FleX data>"})
        threads = " and ".join(str(t) for t in args.threads)
        replace_section(args.out, "step_speed", provenance(command, threads) + "\n\n" + "\n".join(step_table(results)))


if __name__ == "__main__":
    main()
