"""A Markdown table of finished `dpi.train` runs: data size, training time, divergence, how its later
validations held (dpi/bench/stability.py), valid and FleX rollout MSE against constant velocity's, and a
figure of FleX rollout MSE against training minutes; or the same command's runs over seeds pooled into one
row (`seed_rows`). Each run dir holds the `metrics.json` and
`.hydra/overrides.yaml` that `dpi.train` writes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from dpi.bench.stability import summary
from dpi.experiments.runs import read_run
from dpi.io.rollouts import RolloutSet, split_paths


def spread(metrics: dict, key: str) -> str:
    """Mean ± std over rollouts; null (a diverged rollout) reads as diverged."""
    mean, std = metrics.get(key), metrics.get(f"{key}_std")
    return "diverged" if mean is None else f"{mean:.3g} ± {std:.2g}"


def against_constant_velocity(rows: list[dict], metrics: list[dict]) -> None:
    """Add how many times lower each run's errors are than constant velocity's on the same env: its
    run of the same seed where there is one (a run that simulates its own rollouts simulates its seed's),
    else the env's first."""
    floors: dict = {}
    for m in metrics:
        if m["model"] == "constant_velocity":
            floors.setdefault(m["env"], m)
            floors.setdefault((m["env"], m.get("seed")), m)
    for row, m in zip(rows, metrics):
        cv = floors.get((m["env"], m.get("seed")), floors.get(m["env"]))
        ratios = []
        for key in ("rollout_mse", "flex/rollout_mse"):
            if cv is not None and m.get(key) and cv.get(key):
                ratios.append(f"{cv[key] / m[key]:.1f}x")
        row["constant velocity / this (valid, FleX)"] = ", ".join(ratios)


def run_row(run: Path) -> tuple[dict, str, dict]:
    """One run's figures, the command that made it, and its metrics.json."""
    finished = read_run(run)
    metrics = {**finished.metrics, "seed": finished.setting("seed")}
    train = RolloutSet(split_paths(finished.data_dir, metrics["env"], "train"))  # relative: where it ran
    shown = [o for o in finished.overrides if not o.startswith(("paths.", "hydra."))]
    row = {
        "env": metrics["env"],
        "model": metrics["model"],
        "train rollouts": len(train),
        "training minutes": round(metrics["train_seconds"] / 60, 1),
        "training steps": metrics["train_steps"],
        "diverged at step": metrics.get("diverged_at_step") or "",
        "validations after the first quarter": summary(run, int(finished.setting("trainer.max_steps"))),
        "valid rollout MSE": spread(metrics, "rollout_mse"),
        "FleX rollout MSE": spread(metrics, "flex/rollout_mse") if "flex/rollout_mse" in metrics else "",
        "ms per step (graph + model)": f"{metrics['graph_ms_per_step']:.1f} + {metrics['model_ms_per_step']:.1f}",
    }
    return row, "python -m dpi.train " + " ".join(shown), metrics


def over_seeds(command: str) -> str:
    """The command with its seed left open: the runs of one recipe over seeds share it."""
    return re.sub(r" seed=\S+", "", command) + " seed=<k>"


def seed_rows(commands: list[str], metrics: list[dict]) -> tuple[list[dict], list[tuple[str, list]]]:
    """One row per command over seeds (`over_seeds`), in first-seen order: mean ± std over the seeds of
    each run's valid and FleX rollout MSE, the worst seed's FleX error over the best's, and how many times
    lower than constant velocity's of the same seed each seed's errors are (its lowest and highest);
    and each row's command with the seeds it ran (`over_seeds`, the seeds)."""
    groups: dict[str, list[dict]] = {}
    for command, m in zip(commands, metrics):
        groups.setdefault(over_seeds(command), []).append(m)
    floors = {(m["env"], m.get("seed")): m for m in metrics if m["model"] == "constant_velocity"}
    rows, made = [], []
    for command, runs in groups.items():
        row = {
            "env": runs[0]["env"],
            "model": runs[0]["model"],
            "seeds": len(runs),
            "training steps": max(m["train_steps"] for m in runs),
            "training minutes": round(float(np.mean([m["train_seconds"] for m in runs])) / 60, 1),
        }
        for key, name in (("rollout_mse", "valid"), ("flex/rollout_mse", "FleX")):
            values = [m.get(key) for m in runs]
            mse, ratio = "", ""
            if all(v is not None for v in values):
                mse = f"{np.mean(values):.3g} ± {np.std(values):.2g}"
                floor = [floors.get((m["env"], m.get("seed")), {}).get(key) for m in runs]
                if runs[0]["model"] != "constant_velocity" and all(floor):
                    ratios = [f / v for f, v in zip(floor, values)]
                    ratio = f"{min(ratios):.1f}-{max(ratios):.1f}x"
            elif any(key in m for m in runs):
                mse = "diverged"
            row[f"{name} rollout MSE"], row[f"constant velocity / this ({name})"] = mse, ratio
        flex = [m.get("flex/rollout_mse") for m in runs]
        row["worst / best seed (FleX)"] = f"{max(flex) / min(flex):.2f}x" if all(flex) else ""
        rows.append(row)
        made.append((command, [m.get("seed") for m in runs]))
    return rows, made


def plot(rows: list[dict], metrics: list[dict], path: Path, caption: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    colours = {}
    for row, m in zip(rows, metrics):
        if m.get("flex/rollout_mse") is None:
            continue
        colour = colours.setdefault(m["env"], f"C{len(colours)}")
        if m["model"] == "constant_velocity":
            ax.axhline(m["flex/rollout_mse"], color=colour, ls="--", lw=0.8, label=f"{m['env']}: constant velocity")
            continue
        size = 20 + 60 * row["train rollouts"] / max(r["train rollouts"] for r in rows)
        ax.scatter(row["training minutes"], m["flex/rollout_mse"], s=size, color=colour)
        ax.annotate(f"{row['train rollouts']}", (row["training minutes"], m["flex/rollout_mse"]), fontsize=7)
    for env, colour in colours.items():
        ax.scatter([], [], color=colour, label=f"{env}: DPI-Net (label: train rollouts)")
    ax.set_yscale("log")
    ax.set_xlabel("training minutes (one thread)")
    ax.set_ylabel("rollout MSE on FleX's rollouts (m$^2$)")
    ax.legend(fontsize=7)
    fig.text(0.01, 0.01, caption, fontsize=6)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def table(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "| " + " | ".join("---" for _ in keys) + " |"]
    lines += ["| " + " | ".join(str(row[k]) for k in keys) + " |" for row in rows]
    return "\n".join(lines)
