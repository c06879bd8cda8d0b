"""Choosing and recording the checkpoint a package ships for an env: of several seeds' runs, the one
with the median valid rollout MSE (the simulated valid split, never FleX's), re-measured as shipped."""

from __future__ import annotations

import datetime
from pathlib import Path

from dpi.configs import compose_config
from dpi.experiments.checkpoint_metrics import evaluate
from dpi.experiments.runs import read_run
from dpi.provenance import hardware

COLUMNS = (
    "name",
    "FleX rollout MSE",
    "valid rollout MSE",
    "seeds' valid MSE",
    "steps",
    "training minutes",
    "command",
    "shipped and measured on",
)


def median_run(runs: list[Path]) -> Path:
    """The run whose valid rollout MSE is the median of `runs`' (the lower middle of an even count)."""
    ranked = sorted(runs, key=lambda run: _valid_mse(read_run(run).metrics))
    return ranked[(len(ranked) - 1) // 2]


def _valid_mse(metrics: dict) -> float:
    """A run's valid rollout MSE; a diverged one's (null in metrics.json) ranks last."""
    value = metrics.get("rollout_mse")
    return float("inf") if value is None else float(value)


def flex_mse(checkpoint: Path, reference: Path, threads: int = 1) -> float:
    """The rollout MSE of `checkpoint` over its env's FleX reference rollouts, as `dpi.evaluate flex=true`."""
    cfg = compose_config(
        "evaluate", [f"ckpt={checkpoint}", "flex=true", f"reference_dir={reference}", f"threads={threads}"]
    )
    return evaluate(cfg)["rollout_mse"]


def record(run: Path, runs: list[Path], flex: float, threads: int) -> dict:
    """What `checkpoints.json` keeps of a shipped run: its figures and command, the date and hardware it
    was shipped and measured on."""
    finished = read_run(run)
    metrics = finished.metrics
    return {
        "env": metrics["env"],
        "flex_rollout_mse": flex,
        "valid_rollout_mse": metrics["rollout_mse"],
        "valid_rollouts": metrics["rollouts"],
        "seeds_valid_rollout_mse": sorted(_valid_mse(read_run(r).metrics) for r in runs),
        "steps": metrics["train_steps"],
        "minutes": round(metrics["train_seconds"] / 60, 1),
        "command": finished.command,
        "shipped_date": datetime.date.today().isoformat(),
        "shipped_hardware": hardware(threads),  # where the FleX figure was measured
    }


def table(records: dict[str, dict]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "| --- | ---: | ---: | --- | ---: | ---: | --- | --- |"]
    for name, r in sorted(records.items()):
        seeds = ", ".join(f"{v:.3g}" for v in r["seeds_valid_rollout_mse"])
        valid = f"{r['valid_rollout_mse']:.3g} ({r['valid_rollouts']} rollouts)"
        lines.append(
            f"| `pretrained:{name}` | {r['flex_rollout_mse']:.3g} | {valid} | {seeds} | {r['steps']} "
            f"| {r['minutes']} | `{r['command']}` | {r['shipped_date']}, {r['shipped_hardware']} |"
        )
    return "\n".join(lines)
