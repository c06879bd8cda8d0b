"""The report's figures: ablation curves with step times, and speed against error per env."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402

from dpi.experiments.runs import Run  # noqa: E402
from dpi.experiments.tables import groups, pareto_front, pooled, train_steps  # noqa: E402

# sweep name prefix -> (the setting it varies, axis label)
ABLATIONS = {
    "ablation_roots": ("model.roots", "roots per object"),
    "ablation_pstep": ("model.propagation_steps", "propagation steps L"),
    "ablation_radius": ("env.neighbor_radius", "neighbourhood radius d (m)"),
    "ablation_heads": ("model.heads", "motion predictors"),
}


def ablation_of(run: Run) -> str | None:
    """The ablation a run belongs to (the prefix of its sweep name), if any."""
    sweep = run.sweep or ""
    return next((name for name in ABLATIONS if sweep.startswith(name)), None)


def ablation_points(runs: list[Run], times: list[dict], ablation: str) -> list[dict]:
    """Per value of the ablation's setting: pooled valid and FleX rollout MSE and the step time."""
    key, _ = ABLATIONS[ablation]
    by_value: dict = {}
    for i, run in enumerate(runs):
        if ablation_of(run) == ablation:
            by_value.setdefault(run.setting(key), []).append(i)
    points = []
    for value in sorted(by_value, key=lambda v: (isinstance(v, str), v)):
        members = by_value[value]
        chosen = [runs[i] for i in members]
        step = sum(times[i]["graph_ms_per_step"] + times[i]["model_ms_per_step"] for i in members) / len(members)
        points.append(
            {
                "value": value,
                "valid": pooled(chosen, "rollout_mse"),
                "flex": pooled(chosen, "flex/rollout_mse"),
                "ms_per_step": step,
                "env": chosen[0].env,
            }
        )
    return points


_LAYOUT = (0, 0.06, 1, 1)  # room for the caption at the bottom


def _finish(fig, path: Path, caption: str) -> None:
    fig.text(0.01, 0.01, caption, fontsize=6, wrap=True)
    fig.tight_layout(rect=_LAYOUT)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_ablation(points: list[dict], ablation: str, path: Path, caption: str) -> None:
    """Rollout MSE (mean +- std over rollouts) against the setting, the step time on a second axis."""
    _, label = ABLATIONS[ablation]
    fig, ax = plt.subplots(figsize=(6, 3.8))
    x = list(range(len(points))) if isinstance(points[0]["value"], str) else [p["value"] for p in points]
    for series, colour in (("valid", "C0"), ("flex", "C1")):
        if not all(p[series] for p in points):  # a curve only where every point was measured
            continue
        shown = [(xi, p[series]) for xi, p in zip(x, points) if math.isfinite(p[series][0])]
        if shown:
            ax.errorbar(
                [s[0] for s in shown],
                [s[1][0] for s in shown],
                yerr=[s[1][1] for s in shown],
                marker="o",
                capsize=3,
                color=colour,
                label=f"rollout MSE, {'simulated valid split' if series == 'valid' else 'FleX rollouts'}",
            )
    ax.set_yscale("log")
    ax.set_xlabel(label)
    ax.set_ylabel("rollout MSE (m$^2$)")
    if isinstance(points[0]["value"], str):
        ax.set_xticks(x, [p["value"] for p in points])
    times = ax.twinx()
    times.plot(x, [p["ms_per_step"] for p in points], "s--", color="C2", label="ms per step (graph + model)")
    times.set_ylabel("ms per step", color="C2")
    times.set_ylim(0, 1.2 * max(p["ms_per_step"] for p in points))
    lines = ax.get_legend_handles_labels()[0] + times.get_legend_handles_labels()[0]
    ax.legend(lines, [line.get_label() for line in lines], fontsize=7)
    ax.set_title(f"{points[0]['env']}: {label}")
    _finish(fig, path, caption)


def speed_error_points(runs: list[Run], times: list[dict]) -> dict[str, list[dict]]:
    """Per env, per (model, variant): the mean step time (graph and model) and the pooled valid MSE,
    with whether it is on the env's Pareto front."""
    per_env: dict[str, list[dict]] = {}
    for (env, model, variant), members in groups(runs).items():
        mse = pooled([runs[i] for i in members], "rollout_mse")
        per_env.setdefault(env, []).append(
            {
                "model": model,
                "variant": variant,
                "steps": train_steps([runs[i] for i in members]),
                "graph_ms": sum(times[i]["graph_ms_per_step"] for i in members) / len(members),
                "model_ms": sum(times[i]["model_ms_per_step"] for i in members) / len(members),
                "mse": mse[0] if mse else math.inf,
            }
        )
    for points in per_env.values():
        finite = [i for i, p in enumerate(points) if math.isfinite(p["mse"])]
        front = pareto_front([(points[i]["graph_ms"] + points[i]["model_ms"], points[i]["mse"]) for i in finite])
        for j, i in enumerate(finite):
            points[i]["front"] = j in front
    return per_env


def _short(override: str) -> str:
    """`model.roots=30` -> `roots=30`: the last part of the key, and the value."""
    key, _, value = override.partition("=")
    return f"{key.split('.')[-1]}={value}"


def plot_speed_error(per_env: dict[str, list[dict]], path: Path, caption: str) -> None:
    """Per env: rollout MSE against ms per step, every model and variant, the Pareto front joined."""
    fig, axes = plt.subplots(1, len(per_env), figsize=(4.2 * len(per_env), 4), squeeze=False)
    models = sorted({p["model"] for points in per_env.values() for p in points})  # one colour per model in every panel
    for ax, (env, points) in zip(axes[0], per_env.items()):
        shown = [p for p in points if math.isfinite(p["mse"])]
        for p in shown:
            colour = f"C{models.index(p['model'])}"
            ax.scatter(p["graph_ms"] + p["model_ms"], p["mse"], color=colour, edgecolor="k" if p["front"] else None)
        front = sorted((p for p in shown if p["front"]), key=lambda p: p["graph_ms"] + p["model_ms"])
        ax.plot(
            [p["graph_ms"] + p["model_ms"] for p in front], [p["mse"] for p in front], "k:", lw=1, label="Pareto front"
        )
        for model in sorted({p["model"] for p in shown}):
            ax.scatter([], [], color=f"C{models.index(model)}", label=model)
        times = [p["graph_ms"] + p["model_ms"] for p in shown]
        if times and max(times) > 10 * min(times):  # a log axis only where the times span a decade
            ax.set_xscale("log")
            ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1, 2, 5)))
            ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # 2x10^0 ... labels overlap
        ax.set_yscale("log")
        ax.set_xlabel("ms per step (graph + model)")
        ax.set_ylabel("valid rollout MSE (m$^2$)")
        ax.set_title(env)
        ax.legend(fontsize=6)
    fig.tight_layout(rect=_LAYOUT)  # the labels below are placed in the final layout's pixels
    for ax, points in zip(axes[0], per_env.values()):
        shown = sorted(
            (p for p in points if math.isfinite(p["mse"]) and p["variant"]),
            key=lambda p: (not p["front"], p["graph_ms"] + p["model_ms"]),
        )
        label_apart(ax, [(p["graph_ms"] + p["model_ms"], p["mse"], _variant_label(p["variant"])) for p in shown])
    _finish(fig, path, caption)


def _variant_label(variant: str) -> str:
    return ", ".join(_short(part) for part in variant.split(", "))


def label_apart(ax, labels: list[tuple[float, float, str]]) -> None:
    """Label points in the given order, leaving out a label that would overlap one already drawn
    (crowded variants would be unreadable; the report's table names every point)."""
    renderer = ax.figure.canvas.get_renderer()
    placed = []
    for x, y, text in labels:
        note = ax.annotate(text, (x, y), xytext=(3, 2), textcoords="offset points", fontsize=6)
        box = note.get_window_extent(renderer)
        if any(box.overlaps(other) for other in placed):
            note.remove()
        else:
            placed.append(box)
