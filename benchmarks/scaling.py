"""Milliseconds per step and peak memory against particle count: a block of fluid from 1 thousand to
100 thousand particles, graph building and model apart (dpi/bench/scaling.py says how).

    python benchmarks/scaling.py [--particles 1000 3000 10000 30000 100000] [--threads 1]
        [--precision float32] [--device cpu|cuda] [--out docs/speed.md] [--figure docs/figures/scaling.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpi.bench.scaling import figure, measure, row, scaling_table, setup
from dpi.provenance import provenance, replace_section


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--precision", default="float32")
    parser.add_argument("--repeats", type=int, default=3, help="timed steps per size (one above 30 thousand)")
    parser.add_argument("--device", default="cpu", help="where the model runs (cpu, cuda)")
    parser.add_argument("--out", type=Path, help="a Markdown file whose scaling section to rewrite")
    parser.add_argument("--figure", type=Path, default=Path("docs/figures/scaling.png"))
    args = parser.parse_args()
    simulator, radius = setup(args.threads, args.precision, args.device)
    print("\n".join(scaling_table([])), flush=True)
    results = []
    for count in sorted(args.particles):
        results.append(measure(simulator, radius, count, args.repeats if count <= 30000 else 1))
        print("| " + " | ".join(row(results[-1])) + " |", flush=True)
    command = " ".join(["python benchmarks/scaling.py", *sys.argv[1:]])
    made = provenance(command, args.threads)
    figure(results, args.figure, made.replace("Made by ", "").replace("`", ""))
    if args.out:
        replace_section(args.out, "scaling", made + "\n\n" + "\n".join(scaling_table(results)))


if __name__ == "__main__":
    main()
