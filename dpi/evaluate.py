"""python -m dpi.evaluate ckpt=<ckpt> [env=<env>] [data=<dir>] [split=valid]: rollout metrics.

`ckpt` is a project checkpoint (`.ckpt`, which carries its env and model) or an original DPI-Net
state_dict (`.pth`, read with `env=` and `model=` settings). `data` is a project data dir
(`<data>/<env>/<split>.h5`) or an original per-frame layout dir (`<data>/<split>/<rollout>/<frame>.h5`),
where that layout's own `stat.h5` normalises an original checkpoint.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from dpi.entry import finish, output_dir
from dpi.errors import UserError, exit_on_user_error
from dpi.graph.builder import GraphBuilder
from dpi.io.rollouts import Rollout, RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.metrics import rollout_metrics
from dpi.rollout import StepTimer, rollout_model
from dpi.scene import Scene


def evaluate_split(model: torch.nn.Module, builder: GraphBuilder, rollouts: RolloutSet | Sequence[Rollout],
                   max_rollouts: int | None = None, progress: bool = True) -> dict:
    """Open-loop rollouts of every rollout (or the first `max_rollouts`): mean and std over rollouts of
    each metric, the per-rollout rollout MSE, and the time per step."""
    count = len(rollouts) if max_rollouts is None else min(int(max_rollouts), len(rollouts))
    timer = StepTimer()
    per_rollout = []
    for index in tqdm(range(count), desc="rollouts", unit="rollout", disable=not progress):
        rollout = rollouts.rollout(index) if isinstance(rollouts, RolloutSet) else rollouts[index]
        predicted = rollout_model(model, builder, rollout, builder.scene.dt, where=f"rollout {index}", timer=timer)
        per_rollout.append(rollout_metrics(predicted.positions, rollout.positions, rollout.material))
    result: dict = {"rollouts": count}
    for key in per_rollout[0]:
        values = [m[key] for m in per_rollout if key in m]
        result[key] = float(np.mean(values))
        result[f"{key}_std"] = float(np.std(values))
    result["rollout_mse_per_rollout"] = [m["rollout_mse"] for m in per_rollout]
    steps = max(timer.steps, 1)
    result.update(graph_ms_per_step=1000 * timer.graph_seconds / steps, model_ms_per_step=1000 * timer.model_seconds / steps,
                  relations_per_step=timer.relations / steps, threads=torch.get_num_threads(), device="cpu")
    return result


def is_original_layout(data: Path, split: str) -> bool:
    return (data / split / "0" / "0.h5").is_file()


def _model_args(cfg: DictConfig) -> dict:
    args = OmegaConf.to_container(cfg.model, resolve=True)
    for key in ("_target_", "_partial_", "name", "features"):
        args.pop(key, None)
    return args


def load_model(cfg: DictConfig, data: Path) -> torch.nn.Module:
    ckpt = Path(str(cfg.ckpt))
    if not ckpt.is_file():
        raise UserError(f"ckpt={ckpt}: no such file")
    if ckpt.suffix == ".pth":
        from dpi.model.original import load_original_checkpoint, read_original_stats

        if is_original_layout(data, cfg.split):
            stats = read_original_stats(data / "stat.h5")
        else:
            stats = load_or_compute_stats(RolloutSet(split_paths(data, cfg.env.name, "train")))
        return load_original_checkpoint(ckpt, cfg.env, stats, **_model_args(cfg))
    from tasks.dynamics import DynamicsTask

    try:
        task = DynamicsTask.load_from_checkpoint(ckpt, map_location="cpu")
    except Exception as error:  # Lightning raises several kinds for a foreign file
        raise UserError(f"ckpt={ckpt}: not a project checkpoint: {error}") from None
    return task.model.eval()


def load_rollouts(cfg: DictConfig, scene: Scene, data: Path) -> RolloutSet | list[Rollout]:
    if is_original_layout(data, cfg.split):
        from dpi.io.import_dpinet import rollout_dirs, import_rollout

        env = OmegaConf.create({**OmegaConf.to_container(cfg.env, resolve=True), "name": scene.name})
        return [import_rollout(env, scene, d) for d in rollout_dirs(data / cfg.split)]
    return RolloutSet(split_paths(data, scene.name, cfg.split))


def evaluate(cfg: DictConfig) -> dict:
    torch.set_num_threads(int(cfg.threads))
    data = Path(str(cfg.data))
    model = load_model(cfg, data)
    if model.scene.name != cfg.env.name:
        raise UserError(f"env={cfg.env.name}: the checkpoint was trained on {model.scene.name}")
    builder = GraphBuilder(model.scene, cfg.neighbor_backend, **model.graph_settings)
    result = evaluate_split(model, builder, load_rollouts(cfg, model.scene, data), cfg.get("max_rollouts"))
    result.update(env=model.scene.name, ckpt=str(cfg.ckpt), data=str(data), split=cfg.split)
    return result


@hydra.main(config_path="../conf", config_name="evaluate", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    output_dir(cfg)
    finish(cfg, evaluate(cfg))


if __name__ == "__main__":
    main()
