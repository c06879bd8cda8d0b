"""The control results as docs: per env and method the Chamfer distance to the target (mean and std
over episodes), planning seconds per executed step, model and simulator steps; the paired differences
between methods on the same episodes, with their standard errors; rs_to_id's estimates against the
truth, after each executed part; a picture of an episode; and random shooting's 20 candidates rolled out as one
batch against one after another, in one process. Runs of one env (split by control.first_episode)
are pooled.
"""

from __future__ import annotations

import json
import shutil
import statistics
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from dpi.configs import CONF_DIR
from dpi.control.methods import Planner, PlanSettings, mean_identification
from dpi.control.scenes import control_for
from dpi.entry import setup_process
from dpi.simulator import LearnedSimulator
from tasks.checkpoints import load_task


def read_runs(runs: list[Path]) -> dict[str, dict]:
    """env -> {"episodes": [...], "commands": [...], "dirs": [...]}, from each run's episodes.jsonl."""
    pooled: dict[str, dict] = defaultdict(lambda: {"episodes": [], "commands": [], "dirs": []})
    for run in runs:
        cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
        overrides = OmegaConf.load(run / ".hydra" / "overrides.yaml")
        entry = pooled[str(cfg.env.name)]
        entry["episodes"] += [json.loads(line) for line in (run / "episodes.jsonl").read_text().splitlines()]
        # the checkpoint's path is the user's own: name what it is instead
        kept = [
            "ckpt=<run>/checkpoints/best.ckpt" if o.startswith("ckpt=") and "pretrained:" not in o else o
            for o in overrides
            if not o.startswith(("paths.", "hydra."))
        ]
        entry["commands"].append("python -m dpi.control " + " ".join(kept))
        entry["dirs"].append(run)
    return pooled


def method_table(episodes: list[dict]) -> list[str]:
    methods = list(episodes[0]["methods"])
    lines = [
        "| method | Chamfer distance | ± std | plan seconds per executed step | model steps | simulator steps |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for method in methods:
        runs = [e["methods"][method] for e in episodes]
        chamfer = [r["chamfer"] for r in runs]
        lines.append(
            f"| {method} | {np.mean(chamfer):.4f} | {np.std(chamfer):.4f} | "
            f"{np.mean([r['plan_seconds_per_step'] for r in runs]):.2f} | "
            f"{np.mean([r['model_steps'] for r in runs]):.0f} | {np.mean([r['sim_steps'] for r in runs]):.0f} |"
        )
    return lines


# (worse, better) in the paper's order; each difference is taken on the same episodes
PAIRS = (
    ("random", "rs"),
    ("rs", "rs_to"),
    ("rs_to", "rs_to_mpc"),
    ("rs_to_mpc_guess", "rs_to_id"),
    ("rs_to_id", "rs_to_mpc"),
)


def paired_table(episodes: list[dict]) -> list[str]:
    """Per pair of methods both run: the mean of (first - second) Chamfer distance over the episodes,
    its standard error, and whether the first is worse beyond two standard errors."""
    methods = episodes[0]["methods"]
    lines = [
        "| first - second | mean difference | standard error | mean / standard error | order |",
        "| --- | ---: | ---: | ---: | --- |",
    ]
    for first, second in PAIRS:
        if first not in methods or second not in methods:
            continue
        diff = np.array([e["methods"][first]["chamfer"] - e["methods"][second]["chamfer"] for e in episodes])
        error = diff.std(ddof=1) / np.sqrt(len(diff)) if len(diff) > 1 else float("nan")
        ratio = diff.mean() / error if error > 0 else float("nan")
        if not np.isfinite(ratio):
            order = "no spread to judge by"
        elif ratio >= 2:
            order = "beyond 2 standard errors"
        else:
            order = "reversed" if ratio <= -2 else "within 2 standard errors"
        lines.append(f"| {first} - {second} | {diff.mean():.4f} | {error:.4f} | {ratio:.1f} | {order} |")
    return lines


def identification_by_part(episodes: list[dict]) -> list[str]:
    """Per parameter: the estimate's mean error after each executed part and the starting guess's, as
    fractions of the range (the `identification` of rs_to_id's records)."""
    mean = mean_identification([e["methods"]["rs_to_id"]["identification"] for e in episodes])
    parts = len(next(iter(mean.values()))["estimate_error"])
    header = " | ".join(f"after part {p + 1}" for p in range(parts))
    lines = [f"| parameter | starting guess | {header} |", "| --- | ---: |" + " ---: |" * parts]
    for name, errors in mean.items():
        after = " | ".join(f"{x:.3f}" for x in errors["estimate_error"])
        lines.append(f"| {name} | {errors['guess_error']:.3f} | {after} |")
    return lines


def identification_table(episodes: list[dict], ranges: dict[str, tuple[float, float]]) -> list[str]:
    """Per parameter: the mean absolute error of the final estimate and of the starting guess (the
    middle of the range), as a fraction of the range."""
    lines = ["| parameter | estimate error | starting guess error | episodes |", "| --- | --- | --- | --- |"]
    for name, (low, high) in ranges.items():
        truth = np.array([e["truth"][name] for e in episodes])
        estimate = np.array([e["methods"]["rs_to_id"]["estimate"][name] for e in episodes])
        guess = (low + high) / 2
        span = high - low
        lines.append(
            f"| {name} | {np.abs(estimate - truth).mean() / span:.3f} | "
            f"{np.abs(guess - truth).mean() / span:.3f} | {len(episodes)} |"
        )
    return lines


def time_candidates(ckpt: Path, repeats: int) -> dict:
    """Random shooting's candidate rollouts over the whole horizon: one batch against one by one."""
    task = load_task(ckpt)
    env = OmegaConf.create(dict(task.hparams.env))
    control = control_for(env, OmegaConf.load(CONF_DIR / "control_env" / f"{env.name}.yaml"))
    planner = Planner(LearnedSimulator(task.model), control, PlanSettings())
    episode = control.start(np.random.default_rng(0))
    structure = planner.structure(episode)
    plans = control.sample(episode, np.random.default_rng(1), 20)
    params = planner.true_params(episode)
    seconds = {1: [], 20: []}
    with torch.no_grad():
        for _ in range(repeats):
            for batch in (1, 20):
                planner.settings.batch = batch
                began = time.perf_counter()
                planner.final_positions(episode, structure, plans, params)
                seconds[batch].append(time.perf_counter() - began)
    steps = control.steps_left(episode)
    one, batched = statistics.median(seconds[1]), statistics.median(seconds[20])
    return {"env": env.name, "steps": steps, "particles": len(episode.x), "one": one, "batched": batched}


def method_sections(runs: list[Path], figures: Path | None, section: str) -> list[str]:
    """Per env: its commands, the method table, rs_to_id's estimates, a picture of its first episode."""
    body = []
    for env, entry in sorted(read_runs(runs).items()):
        episodes = entry["episodes"]
        body += [f"### {env}: {len(episodes)} episodes", "", *[f"- `{c}`" for c in entry["commands"]], ""]
        body += method_table(episodes) + [""]
        body += ["Paired differences of the Chamfer distance over the same episodes:", ""]
        body += paired_table(episodes) + [""]
        if all("identification" in e["methods"].get("rs_to_id", {}) for e in episodes):
            body += [
                "rs_to_id's estimates after each executed part (mean error over episodes, fractions of the range):",
                "",
            ]
            body += identification_by_part(episodes) + [""]
        elif "rs_to_id" in episodes[0]["methods"]:
            cfg = OmegaConf.load(entry["dirs"][0] / ".hydra" / "config.yaml")
            ranges = {name: tuple(bounds) for name, bounds in cfg.env.physical_params.items()}
            body += ["rs_to_id's parameter estimates (mean absolute error over episodes, fractions of the range):", ""]
            body += identification_table(episodes, ranges) + [""]
        picture = entry["dirs"][0] / f"episode_{episodes[0]['episode']}.png"
        if figures and picture.is_file():
            figures.mkdir(parents=True, exist_ok=True)
            shutil.copy(picture, figures / f"{env}.png")
            body += [f"![{env}: start, target and each method's result](figures/{section}/{env}.png)", ""]
    return body


def timing_table(checkpoints: list[Path], threads: list[int], repeats: int) -> list[str]:
    lines = [
        "| env | threads | particles | steps | 20 one by one (s) | 20 as one batch (s) | batch speed-up |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for count in threads:
        setup_process(count)
        for ckpt in checkpoints:
            t = time_candidates(ckpt, repeats)
            lines.append(
                f"| {t['env']} | {count} | {t['particles']} | {t['steps']} | {t['one']:.1f} | {t['batched']:.1f} | "
                f"{t['one'] / t['batched']:.2f}x |"
            )
            print(lines[-1], flush=True)
    return lines
