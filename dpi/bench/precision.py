"""bf16 against float32: rollout MSE and model milliseconds per step of the same weights.

The released FluidFall checkpoint rolls out its own FleX rollouts (normalised by their stat.h5); each
project checkpoint rolls out its env's FleX rollouts (`dpi.evaluate flex=true`). Each is evaluated at
`precision=float32` and then `precision=bf16`, in one process.
"""

from __future__ import annotations

from pathlib import Path

from dpi.bench.markdown import table
from dpi.configs import compose_config
from dpi.experiments.checkpoint_metrics import evaluate

RELEASED = "checkpoints/FluidFall_net_epoch_12_iter_180000.pth"


def runs(reference: Path, checkpoints: list[Path]) -> list[tuple[str, list[str]]]:
    """(label, dpi.evaluate overrides) per model."""
    data = reference / "data_FluidFall"
    released = [f"ckpt={reference / RELEASED}", "env=fluidfall", "model.roots=0", f"data={data}"]
    listed = [("released FluidFall (paper sizes)", released)]
    for ckpt in checkpoints:
        listed.append(
            (f"{ckpt.parent.parent.name} (CPU recipe)", [f"ckpt={ckpt}", "flex=true", f"reference_dir={reference}"])
        )
    return listed


def measure(overrides: list[str], threads: int, device: str) -> dict[str, dict]:
    """`dpi.evaluate`'s result per precision."""
    settings = [f"threads={threads}", f"device={device}"]
    composed = {p: compose_config("evaluate", [*overrides, f"precision={p}", *settings]) for p in ("float32", "bf16")}
    return {p: evaluate(cfg) for p, cfg in composed.items()}


HEADER = [
    "model",
    "env",
    "FleX rollouts",
    "rollout MSE float32",
    "bf16",
    "bf16 / float32",
    "model ms float32",
    "bf16",
    "speed-up",
]


def row(label: str, results: dict[str, dict]) -> list[str]:
    full, low = results["float32"], results["bf16"]
    return [
        label,
        full["env"],
        str(full["rollouts"]),
        f"{full['rollout_mse']:.3e}",
        f"{low['rollout_mse']:.3e}",
        f"{low['rollout_mse'] / full['rollout_mse']:.2f}",
        f"{full['model_ms_per_step']:.1f}",
        f"{low['model_ms_per_step']:.1f}",
        f"{full['model_ms_per_step'] / low['model_ms_per_step']:.2f}x",
    ]


def precision_table(rows: list[list[str]]) -> list[str]:
    return table(HEADER, rows, align=["l", "l"] + ["r"] * 7)
