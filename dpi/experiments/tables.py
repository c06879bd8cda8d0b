"""Markdown tables and the grouped figures of a report: runs that differ only in their seed pooled."""

from __future__ import annotations

import math
import re

import numpy as np

from dpi.experiments.runs import Run

# The paper's Table 1 (rollout MSE on its FleX test sets, x 1e-2), DPI-Net column.
PAPER_DPI = {"fluidfall": 0.15, "boxbath": 2.03, "fluidshake": 1.89, "ricegrip": 0.13}
SCALE = 1e-2  # tables print rollout MSE in units of 1e-2 m^2, as the paper
DIVERGED = 1.0  # m^2: a rollout MSE above this has left every scene (each about 1 m across)


def markdown(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "| " + " | ".join("---" for _ in keys) + " |"]
    lines += ["| " + " | ".join(str(row[k]) for k in keys) + " |" for row in rows]
    return "\n".join(lines)


def per_rollout(run: Run, key: str) -> list[float]:
    """A run's rollout MSE per rollout (`rollout_mse` or `flex/rollout_mse`); a diverged one (not finite,
    or above `DIVERGED`) is inf, so that one exploded rollout does not stand for the model's error."""
    values = run.metrics.get(f"{key}_per_rollout")
    if values is None:
        values = [run.metrics[key]] if key in run.metrics else []
    return [math.inf if v is None or not float(v) <= DIVERGED else float(v) for v in values]


def pooled(runs: list[Run], key: str) -> tuple[float, float, int] | None:
    """Mean and std over the rollouts of all `runs` together, and how many diverged (not in the mean)."""
    values = [v for run in runs for v in per_rollout(run, key)]
    if not values:
        return None
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return math.inf, math.inf, len(values)
    return float(np.mean(finite)), float(np.std(finite)), len(values) - len(finite)


def spread(value: tuple[float, float, int] | None) -> str:
    if value is None:
        return ""
    mean, std, diverged = value
    if not math.isfinite(mean):
        return "diverged"
    text = f"{mean / SCALE:.3g} ± {std / SCALE:.2g}"
    return text + (f" ({diverged} diverged)" if diverged else "")


def natural(text: str) -> list:
    """A sort key that orders the numbers in `text` by value (roots=5 before roots=10)."""
    return [float(part) if i % 2 else part for i, part in enumerate(re.split(r"(\d+(?:\.\d+)?)", text))]


def train_steps(runs: list[Run]) -> str:
    """The training steps of runs pooled in one row ("" for a model with nothing to train): rows of
    different sweeps may differ in budget as well as in their variant."""
    steps = sorted({int(run.metrics.get("train_steps") or 0) for run in runs} - {0})
    return "/".join(str(s) for s in steps)


def groups(runs: list[Run]) -> dict[tuple[str, str, str], list[int]]:
    """Indices of the runs per (env, model, variant): runs that differ only in their seed."""
    grouped: dict[tuple[str, str, str], list[int]] = {}
    for i, run in enumerate(runs):
        grouped.setdefault((run.env, run.model, run.variant), []).append(i)
    return dict(sorted(grouped.items(), key=lambda item: (item[0][0], item[0][1], natural(item[0][2]))))


def results_table(runs: list[Run], times: list[dict]) -> list[dict]:
    """The Table-1 style rows: rollout MSE (x 1e-2) per env, model and variant, with re-measured times."""
    rows = []
    for (env, model, variant), members in groups(runs).items():
        chosen = [runs[i] for i in members]
        paper = PAPER_DPI.get(env) if model == "dpi" and not variant else None
        rows.append(
            {
                "env": env,
                "model": model,
                "variant": variant or "preset",
                "seeds": len({run.setting("seed") for run in chosen}),
                "steps": train_steps(chosen),
                "valid rollout MSE (x1e-2)": spread(pooled(chosen, "rollout_mse")),
                "FleX rollout MSE (x1e-2)": spread(pooled(chosen, "flex/rollout_mse")),
                "paper, FleX (x1e-2)": "" if paper is None else paper,
                "graph ms/step": f"{np.mean([times[i]['graph_ms_per_step'] for i in members]):.2f}",
                "model ms/step": f"{np.mean([times[i]['model_ms_per_step'] for i in members]):.2f}",
            }
        )
    return rows


def pareto_front(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both time and error (lower is better in both)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


# The paper's orderings (its Table 1 and heads ablation): in each pair the first (model, variant) has
# the lower rollout error.
PAPER_ORDER = (
    (("dpi", ""), ("dpi_nohier", "")),
    (("dpi", ""), ("hrn", "")),
    (("dpi", ""), ("constant_velocity", "")),
    (("dpi", ""), ("dpi", "model.heads=unified")),
)


def _label(model: str, variant: str) -> str:
    return f"{model} ({variant})" if variant else model


def seed_errors(runs: list[Run], key: str) -> list[float]:
    """One rollout error per seed: the mean over its runs' rollouts (inf where a rollout diverged, unlike
    `pooled`: a seed that diverged once is not a good seed)."""
    per_seed: dict = {}
    for run in runs:
        per_seed.setdefault(run.setting("seed"), []).extend(per_rollout(run, key))
    return [float(np.mean(values)) if values else math.inf for values in per_seed.values()]


def order_verdict(first: list[float], second: list[float]) -> str:
    """Whether `first` is below `second` beyond the seeds' spread (mean ± std over seeds apart), within
    it, or reversed (beyond or within)."""
    first_finite, second_finite = (all(map(math.isfinite, errors)) for errors in (first, second))
    if not first_finite:
        return "reversed (the first diverged)" if second_finite else "both diverged"
    if not second_finite:
        return "holds (the second diverged)"
    (m1, s1), (m2, s2) = ((float(np.mean(v)), float(np.std(v))) for v in (first, second))
    if m1 + s1 < m2 - s2:
        return "holds beyond the seeds' spread"
    if m1 <= m2:
        return "holds within the seeds' spread"
    return "reversed beyond the seeds' spread" if m1 - s1 > m2 + s2 else "reversed within the seeds' spread"


def _mean_std(errors: list[float]) -> str:
    if not all(map(math.isfinite, errors)):
        return f"{sum(not math.isfinite(e) for e in errors)} of {len(errors)} seeds diverged"
    mean, std = float(np.mean(errors)), float(np.std(errors))
    std = std if std > 1e-6 * mean else 0.0  # seeds that agree to rounding (constant velocity on FleX)
    return f"{spread((mean, std, 0))} ({len(errors)})"


def orderings_table(runs: list[Run]) -> list[dict]:
    """Per env, each of the paper's orderings whose two cells both have runs: each cell's mean ± std
    over seeds (FleX's rollouts where every run of both has them, else the valid split) and the verdict."""
    cells = {key: [runs[i] for i in members] for key, members in groups(runs).items()}
    rows = []
    for env in sorted({run.env for run in runs}):
        for first, second in PAPER_ORDER:
            pair = [cells.get((env, *cell)) for cell in (first, second)]
            if not all(pair):
                continue
            flex = all("flex/rollout_mse" in run.metrics for cell in pair for run in cell)
            key = "flex/rollout_mse" if flex else "rollout_mse"
            errors = [seed_errors(cell, key) for cell in pair]
            shown = [_mean_std(e) for e in errors]
            rows.append(
                {
                    "env": env,
                    "paper's order": f"{_label(*first)} < {_label(*second)}",
                    "judged on": "FleX" if flex else "valid",
                    "first (x1e-2, seeds)": shown[0],
                    "second (x1e-2, seeds)": shown[1],
                    "verdict": order_verdict(*errors),
                }
            )
    return rows
