"""A Markdown table of finished `dpi.train` runs: data size, training time, valid and FleX rollout MSE.

    python benchmarks/collect_runs.py <run dir> [<run dir> ...] [--out docs/results.md --section NAME]

Each run dir holds the `metrics.json` and `.hydra/overrides.yaml` that `dpi.train` writes. With `--out`
the table, each run's command and the date and hardware replace the `NAME` section of that file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import yaml
from omegaconf import OmegaConf

from dpi.io.rollouts import RolloutSet, split_paths
from dpi.provenance import provenance, replace_section


def run_row(run: Path) -> tuple[dict, str]:
    """One run's figures and the command that made it."""
    metrics = json.loads((run / "metrics.json").read_text())
    overrides = yaml.safe_load((run / ".hydra" / "overrides.yaml").read_text()) or []
    config = OmegaConf.load(run / ".hydra" / "config.yaml")
    train = RolloutSet(split_paths(OmegaConf.select(config, "paths.data_dir"), metrics["env"], "train"))
    shown = [o for o in overrides if not o.startswith(("paths.", "hydra."))]
    max_time = OmegaConf.select(config, "trainer.max_time")
    if max_time and not any(o.startswith("trainer.max_time=") for o in shown):
        shown.append(f"trainer.max_time={max_time}")  # presets change; the run's own limit stays true
    row = {
        "env": metrics["env"],
        "model": metrics["model"],
        "train rollouts": len(train),
        "training minutes": round(metrics["train_seconds"] / 60, 1),
        "training steps": metrics["train_steps"],
        "valid rollout MSE": f"{metrics['rollout_mse']:.3g} ± {metrics['rollout_mse_std']:.2g}",
        "FleX rollout MSE": f"{metrics['flex/rollout_mse']:.3g} ± {metrics['flex/rollout_mse_std']:.2g}"
        if "flex/rollout_mse" in metrics
        else "",
        "ms per step (graph + model)": f"{metrics['graph_ms_per_step']:.1f} + {metrics['model_ms_per_step']:.1f}",
    }
    return row, "python -m dpi.train " + " ".join(shown)


def table(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "| " + " | ".join("---" for _ in keys) + " |"]
    lines += ["| " + " | ".join(str(row[k]) for k in keys) + " |" for row in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--section", default="runs")
    parser.add_argument("--threads", type=int, default=1, help="torch threads the runs used")
    args = parser.parse_args()
    rows, commands = zip(*(run_row(run) for run in args.runs))
    text = table(list(rows))
    print(text)
    if args.out:
        made = "\n".join(f"- `{c}`" for c in commands)
        body = (
            f"{provenance('python benchmarks/collect_runs.py <run dirs>', args.threads)}\n\nRuns:\n\n{made}\n\n{text}"
        )
        replace_section(args.out, args.section, body)


if __name__ == "__main__":
    main()
