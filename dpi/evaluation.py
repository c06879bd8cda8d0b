"""Rollout evaluation: open-loop rollouts of a model over a split, with metrics and step times."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from dpi.errors import UserError
from dpi.io.flex import import_rollout, rollout_dirs
from dpi.io.rollouts import Rollout, RolloutSet, split_paths
from dpi.metrics import rollout_metrics
from dpi.scene import Scene
from dpi.sim.scenes import shape_extents_of
from dpi.simulator import LearnedSimulator, StepTimer, model_device


def evaluate_split(
    simulator: LearnedSimulator,
    rollouts: RolloutSet | Sequence[Rollout],
    max_rollouts: int | None = None,
    progress: bool = True,
    batch: int = 1,
) -> dict:
    """Open-loop rollouts of every rollout (or the first `max_rollouts`), `batch` at a time advanced
    together (`LearnedSimulator.rollout`): mean and std over rollouts of each metric, the per-rollout rollout MSE,
    and the time per step."""
    count = len(rollouts) if max_rollouts is None else min(int(max_rollouts), len(rollouts))
    timer = StepTimer()
    per_rollout = []
    bar = tqdm(total=count, desc="rollouts", unit="rollout", disable=not progress)
    for first in range(0, count, batch):
        indices = range(first, min(first + batch, count))
        chosen = [nth_rollout(rollouts, i) for i in indices]
        where = [f"rollout {i}" for i in indices]
        for rollout, predicted in zip(chosen, simulator.rollout(chosen, where, timer)):
            per_rollout.append(rollout_metrics(predicted.positions, rollout.positions, rollout.material))
        bar.update(len(chosen))
    bar.close()
    result: dict = {"rollouts": count}
    for key in per_rollout[0]:
        values = [m[key] for m in per_rollout if key in m]
        result[key] = float(np.mean(values))
        result[f"{key}_std"] = float(np.std(values))
    result["rollout_mse_per_rollout"] = [m["rollout_mse"] for m in per_rollout]
    steps = max(timer.steps, 1)
    result.update(
        graph_ms_per_step=1000 * timer.graph_seconds / steps,
        model_ms_per_step=1000 * timer.model_seconds / steps,
        relations_per_step=timer.relations / steps,
        threads=torch.get_num_threads(),
        device=str(model_device(simulator.model)[0]),
    )
    return result


def is_flex_layout(data: Path, split: str) -> bool:
    """Whether `data` holds the original per-frame layout (`<split>/<rollout>/<frame>.h5`)."""
    return (Path(data) / split / "0" / "0.h5").is_file()


def nth_rollout(rollouts: RolloutSet | Sequence[Rollout], index: int) -> Rollout:
    """Rollout `index` of a split, read from its file or taken from memory."""
    return rollouts.rollout(index) if isinstance(rollouts, RolloutSet) else rollouts[index]


def rollout_source(env: Mapping[str, Any], data: str | Path, flex: bool, reference_dir: str | Path) -> Path:
    """The folder a split is read from: the env's FleX rollouts in `reference_dir` (`flex`), else `data`."""
    path = flex_dir(reference_dir, env) if flex else Path(str(data))
    if not path.is_dir():
        raise UserError(f"{'reference_dir' if flex else 'data'}: no such directory {path}")
    return path


def flex_dir(reference_dir: str | Path, env: Mapping[str, Any]) -> Path:
    """The original release's data folder of an env: `<reference_dir>/data_<Env>`."""
    return Path(reference_dir) / f"data_{env['original_layout']['name']}"


def load_rollouts(env: Mapping[str, Any], data: Path, split: str) -> RolloutSet | list[Rollout]:
    """A split's rollouts: project rollout files under `data`, or the original layout converted in memory
    (read as the env describes it, whatever hierarchy a model adds)."""
    data = Path(data)
    if is_flex_layout(data, split):
        env_cfg = OmegaConf.create(OmegaConf.to_container(OmegaConf.create(dict(env)), resolve=True))
        scene = Scene.from_config(env_cfg)
        return [import_rollout(env_cfg, scene, d, shape_extents_of(scene.name)) for d in rollout_dirs(data / split)]
    return RolloutSet(split_paths(data, str(env["name"]), split))
