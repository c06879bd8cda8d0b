"""A Markdown table of finished `dpi.train` runs: data size, training time, divergence, the validations after
the first quarter against constant velocity, valid and FleX rollout MSE (dpi/bench/runs_table.py).

    python benchmarks/collect_runs.py <run dir> [<run dir> ...] [--out docs/results.md --section typed]
        [--plot docs/figures/typed.png] [--seeds]

With `--seeds` the runs of one command over seeds are one row (mean ± std over the seeds). With `--out` the
table, each command and the date and hardware replace the section of that file; with `--plot` also a figure of
the FleX rollout MSE against training minutes, linked from that section.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.runs_table import against_constant_velocity, plot, run_row, seed_rows, table
from dpi.provenance import provenance, replace_section


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--section", default="runs")
    parser.add_argument("--threads", type=int, default=1, help="torch threads the runs used")
    parser.add_argument("--plot", type=Path, help="a PNG of FleX rollout MSE against training minutes")
    parser.add_argument("--seeds", action="store_true", help="one row per command over seeds")
    args = parser.parse_args()
    rows, commands, metrics = zip(*(run_row(run) for run in args.runs))
    against_constant_velocity(list(rows), list(metrics))
    text = table(list(rows))
    made = "\n".join(f"- `{c}`" for c in commands)
    if args.seeds:
        pooled, commands = seed_rows(list(commands), list(metrics))
        text = table(pooled)
        made = "\n".join(f"- `{c}`, k = {', '.join(map(str, seeds))}" for c, seeds in commands)
    print(text)
    made_by = provenance(
        "python benchmarks/collect_runs.py <run dirs>" + (" --seeds" if args.seeds else ""), args.threads
    )
    if args.plot:
        plot(list(rows), list(metrics), args.plot, made_by.replace("`", ""))
    if args.out:
        body = f"{made_by}\n\nRuns:\n\n{made}\n\n{text}"
        if args.plot:
            body += f"\n\n![FleX rollout MSE against training minutes]({args.plot.relative_to(args.out.parent)})"
        replace_section(args.out, args.section, body)


if __name__ == "__main__":
    main()
