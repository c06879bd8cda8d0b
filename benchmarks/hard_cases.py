"""Trained checkpoints on cases harder than their training data: rollouts 10x as long, and scenes with
2x and 4x the particles (dpi/bench/hard_cases.py says what each column measures).

    python benchmarks/hard_cases.py --checkpoints <ckpt> ... [--rollouts 3] [--factor 10]
        [--contain true|false] [--out docs/hard_cases.md]

`--contain` rolls every checkpoint out with predictions kept inside the container (`model.contain`) or
without, whatever it was trained with (as `dpi.evaluate contain=`); left out, each checkpoint's own.

With `--out` the table, a plot of MSE against step and the command, date and hardware replace the
`hard_cases:long` section of that Markdown file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpi.bench.hard_cases import label, measure, plot, scenes_for, table, trained_by
from dpi.entry import setup_process
from dpi.provenance import provenance, replace_section, shown_command
from tasks.checkpoints import load_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoints", nargs="+", type=Path, required=True)
    parser.add_argument("--rollouts", type=int, default=3)
    parser.add_argument("--factor", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--contain", choices=("true", "false"), help="override each checkpoint's model.contain")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    setup_process(args.threads)
    results, scenes = [], {}
    for checkpoint in args.checkpoints:
        task = load_task(checkpoint)
        name = task.hparams.env["name"]
        if args.contain is not None:
            task.model.contain = args.contain == "true"  # read by the learned simulator
        if name not in scenes:
            scenes[name] = scenes_for(name, args.rollouts, args.factor)
        results.append(measure(checkpoint, task.model, scenes[name], args.factor))
        print(table(results[-1:], args.factor), flush=True)
    text = table(results, args.factor)
    print(f"\n{text}")
    if args.out:
        command = shown_command("benchmarks/hard_cases.py", {}, lambda a: "<checkpoint>" if a.startswith("/") else a)
        made = provenance(command, args.threads)
        figure = args.out.parent / "figures" / "long_rollouts.png"
        plot(results, figure, made.replace("`", ""))
        runs = "\n".join(f"- {label(r)}: `{trained_by(Path(r['checkpoint']))}`" for r in results)
        body = f"{made}\n\nCheckpoints:\n\n{runs}\n\n{text}\n\n![MSE against step](figures/long_rollouts.png)"
        replace_section(args.out, "hard_cases:long", body)


if __name__ == "__main__":
    main()
