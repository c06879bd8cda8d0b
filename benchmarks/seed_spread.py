"""Each preset over seeds: the validation its checkpoint rule kept, the errors of that checkpoint, the spread
(dpi/bench/seeds.py says what each table holds).

    python benchmarks/seed_spread.py <run dir> [<run dir> ...] [--reference <reference dir>]
        [--valid-rollouts 6] [--threads 1] [--out docs/hard_cases.md]

With `--out` the tables, a figure of every run's validations and the command, date and hardware
replace the `seeds` section of that Markdown file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.seeds import label, measure, plot, rules_table, runs_table, spread_table
from dpi.entry import setup_process
from dpi.provenance import provenance, replace_section, shown_command


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--reference", type=Path, help="the FleX reference dir (data_<Env> folders)")
    parser.add_argument("--valid-rollouts", type=int, default=6)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, help="a Markdown file whose seeds section to rewrite")
    args = parser.parse_args()
    setup_process(args.threads)
    results = [measure(run, args.reference, args.valid_rollouts, args.threads) for run in args.runs]
    tables = [runs_table(results), spread_table(results), rules_table(results, args.valid_rollouts)]
    text = "\n\n".join(t for t in tables if t)
    print(text)
    if args.out:
        runs = set(map(str, args.runs))
        placeholders = {"--reference": "<reference dir>"}
        command = shown_command("benchmarks/seed_spread.py", placeholders, lambda a: "<run dir>" if a in runs else a)
        made = provenance(command, args.threads)
        figure = args.out.parent / "figures" / "seed_spread.png"
        plot(results, figure, made.replace("`", ""))
        commands = "\n".join(f"- {label(r)}: `{r['command']}`" for r in results)
        body = f"{made}\n\nRuns:\n\n{commands}\n\n{text}\n\n![validations per seed](figures/seed_spread.png)"
        replace_section(args.out, "seeds", body)


if __name__ == "__main__":
    main()
