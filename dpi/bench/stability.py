"""Whether a run's validations stayed healthy: those after the first quarter of its steps, each against
constant velocity on the same validation rollouts (`valid/cv_rollout_mse`) and against the best validation
so far. A run that diverges or predicts worse than keeping every velocity fails one of the two."""

from __future__ import annotations

import csv
import math
from pathlib import Path


def validation_history(metrics_csv: Path) -> list[tuple[int, float, float]]:
    """(step, valid rollout MSE, constant velocity's on the same rollouts) of each validation in a CSV
    logger's metrics.csv; a value not finite (a diverged rollout) reads as infinite."""

    def number(text: str) -> float:
        value = float(text) if text else math.inf
        return value if math.isfinite(value) else math.inf

    with open(metrics_csv, newline="") as file:
        rows = [row for row in csv.DictReader(file) if row.get("valid/rollout_mse")]
    return [
        (int(row["step"]), number(row["valid/rollout_mse"]), number(row.get("valid/cv_rollout_mse"))) for row in rows
    ]


def stability(history: list[tuple[int, float, float]], max_steps: int) -> dict:
    """Over the validations after step max_steps / 4: how many there are, how many are above constant
    velocity's error, and the largest ratio of one to the best validation before it (the first included)."""
    best, worst_over_best, judged, above = math.inf, 0.0, 0, 0
    for step, value, floor in history:
        if step >= max_steps / 4:
            judged += 1
            above += value >= floor
            worst_over_best = max(worst_over_best, value / best if math.isfinite(best) else 1.0)
        best = min(best, value)
    return {"validations": judged, "above_constant_velocity": above, "worst_over_best": worst_over_best}


def summary(run: Path, max_steps: int) -> str:
    """One cell: '<above> of <n> above constant velocity, <r>x the best so far' for a run dir that logged
    to CSV (logger=csv), else empty."""
    metrics_csv = run / "csv" / "metrics.csv"
    if not metrics_csv.is_file():
        return ""
    s = stability(validation_history(metrics_csv), max_steps)
    if not s["validations"]:
        return ""
    return f"{s['above_constant_velocity']} of {s['validations']} above CV, {s['worst_over_best']:.3g}x the best so far"
