"""bf16 against float32: rollout MSE and model milliseconds per step, for the same weights
(dpi/bench/precision.py says which rollouts each model runs on).

    python benchmarks/precision.py --reference <reference dir> [--checkpoints <ckpt> ...] [--threads 1]
        [--device cpu|cuda] [--out docs/speed.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.precision import measure, precision_table, row, runs
from dpi.provenance import provenance, replace_section, shown_command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, required=True)
    parser.add_argument("--checkpoints", type=Path, nargs="*", default=[])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu", help="where the models run (cpu, cuda)")
    parser.add_argument("--out", type=Path, help="a Markdown file whose precision section to rewrite")
    args = parser.parse_args()
    print("\n".join(precision_table([])), flush=True)
    rows = []
    for label, overrides in runs(args.reference, args.checkpoints):
        rows.append(row(label, measure(overrides, args.threads, args.device)))
        print("| " + " | ".join(rows[-1]) + " |", flush=True)
    if args.out:
        run_name = lambda a: f"<{Path(a).parent.parent.name}>" if a.endswith(".ckpt") else a  # noqa: E731
        command = shown_command("benchmarks/precision.py", {"--reference": "<reference dir>"}, run_name)
        body = provenance(command, args.threads) + "\n\n" + "\n".join(precision_table(rows))
        replace_section(args.out, "precision", body)


if __name__ == "__main__":
    main()
