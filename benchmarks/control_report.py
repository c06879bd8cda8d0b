"""The control results as docs: per env and method the Chamfer distance to the target, planning time,
model and simulator steps, rs_to_id's estimates, a picture of an episode; with --timing, random
shooting's 20 candidates as one batch against one after another (dpi/bench/control_report.py).

    python benchmarks/control_report.py [--runs <run dir> ...] [--timing <ckpt> ...] [--threads 1 2]
        [--out docs/control.md] [--section control]

With --out the tables replace the `--section` section of that Markdown file (the pictures go to
docs/figures/<section>/) and the timing table the `--timing-section` one, at each of `--threads`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.control_report import method_sections, timing_table
from dpi.entry import setup_process
from dpi.provenance import provenance, replace_section


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, nargs="*", default=[])
    parser.add_argument("--timing", type=Path, nargs="*", default=[])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, nargs="+", default=[1], help="the first also runs the methods' report")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--section", default="control", help="the Markdown section and figure folder written")
    parser.add_argument("--timing-section", default="control_batch", help="the Markdown section --timing writes")
    args = parser.parse_args()
    if not args.runs and not args.timing:
        parser.error("give --runs (dpi.control run dirs), --timing (checkpoints), or both")
    if args.runs:
        setup_process(args.threads[0])
        figures = args.out.parent / "figures" / args.section if args.out else None
        command = "python benchmarks/control_report.py --runs <run dirs>"
        command += f" --section {args.section}" if args.section != "control" else ""
        text = "\n".join([provenance(command, args.threads[0]), "", *method_sections(args.runs, figures, args.section)])
        print(text)
        if args.out:
            replace_section(args.out, args.section, text)
    if args.timing:
        command = (
            f"python benchmarks/control_report.py --timing <checkpoints> --threads {' '.join(map(str, args.threads))}"
        )
        lines = timing_table(args.timing, args.threads, args.repeats)
        if args.out:
            made_by = provenance(f"{command} --repeats {args.repeats}", " and ".join(map(str, args.threads)))
            replace_section(args.out, args.timing_section, made_by + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    main()
