"""Ship an env's checkpoint with the package: of the given runs (seeds of one command), the one with the
median valid rollout MSE, stripped to what loading needs, its FleX rollout MSE re-measured as shipped
(dpi/bench/pretrained.py; dpi/pretrained/checkpoints.json keeps the figures, the tests check them).

    python benchmarks/ship_pretrained.py --name <env> --reference <reference dir> <run dir> [<run dir> ...]
        [--threads 1] [--out docs/results.md]

With `--out` the table of every shipped checkpoint replaces the `pretrained` section of that file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi import pretrained
from dpi.bench.pretrained import flex_mse, median_run, record, table
from dpi.entry import setup_process
from dpi.provenance import provenance, replace_section, shown_command
from tasks.checkpoints import ship_checkpoint


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--name", required=True)
    parser.add_argument("--reference", type=Path, required=True, help="the FleX reference dir (data_<Env> folders)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, help="a Markdown file whose pretrained section to rewrite")
    args = parser.parse_args()
    setup_process(args.threads)
    chosen = median_run(args.runs)
    shipped = ship_checkpoint(chosen / "checkpoints" / "best.ckpt", pretrained.FOLDER / f"{args.name}.ckpt")
    flex = flex_mse(shipped, args.reference, args.threads)  # as shipped: what the tests reproduce
    pretrained.set_record(args.name, record(chosen, args.runs, flex, args.threads))
    text = table(pretrained.records())
    print(text)
    if args.out:
        command = shown_command(
            "benchmarks/ship_pretrained.py",
            {"--reference": "<reference dir>"},
            lambda a: "<run dir>" if Path(a) in args.runs else a,  # Path: a trailing "/" matches too
        )
        replace_section(args.out, "pretrained", f"{provenance(command, args.threads)}\n\n{text}")


if __name__ == "__main__":
    main()
