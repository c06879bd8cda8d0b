"""Our simulator against FleX, per scene, on the figures the simulator issue names (dpi/bench/flex_compare.py).

    python benchmarks/compare_flex.py --reference <reference dir> [--mode replay|fresh] [--envs ...]
        [--out docs/simulator.md]

With `--out` the tables, a summary line and the command, date and hardware replace the
`compare_flex:<mode>` section of that Markdown file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpi.bench.flex_compare import compare
from dpi.provenance import provenance, replace_section
from dpi.sim.scenes import SCENES


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", required=True)
    parser.add_argument("--mode", choices=("replay", "fresh"), default="replay")
    parser.add_argument("--rollouts", type=int, default=3, help="fresh scenes per env (--mode fresh)")
    parser.add_argument("--envs", nargs="+", default=list(SCENES))
    parser.add_argument("--overrides", nargs="*", default=[], help="Hydra overrides, e.g. +env.simulator.x=1")
    parser.add_argument("--out", type=Path, help="a Markdown file whose compare_flex:<mode> section to rewrite")
    args = parser.parse_args()
    tables, within, total = [], 0, 0
    for env in args.envs:
        table, close, count = compare(env, args.reference, args.mode, args.rollouts, args.overrides)
        tables.append(table)
        within, total = within + close, total + count
        print(f"\n{table}", flush=True)
    how = "each FleX rollout replayed" if args.mode == "replay" else f"{args.rollouts} fresh draws per scene"
    summary = f"{within} of {total} figures within 25% of FleX's 3 rollouts per scene ({how})."
    print(f"\n{summary}")
    if args.out:
        shown = [a if not a.startswith("/") else "<reference dir>" for a in sys.argv[1:]]
        body = "\n\n".join([provenance(" ".join(["python benchmarks/compare_flex.py", *shown]), 1), summary, *tables])
        replace_section(args.out, f"compare_flex:{args.mode}", body)


if __name__ == "__main__":
    main()
