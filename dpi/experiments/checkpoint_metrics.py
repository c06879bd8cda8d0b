"""A checkpoint's rollout metrics from an `evaluate` config (conf/evaluate.yaml): what `python -m
dpi.evaluate` prints, for benchmarks and reports to call in-process.

`ckpt` is a project checkpoint (`.ckpt`, which carries its env, model and train statistics) or an
original DPI-Net state_dict (`.pth`, read with `env=` and `model=` settings). A project checkpoint is
normalised by its own statistics; an original one by the layout's `stat.h5` (else the train split's).
"""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from dpi.entry import setup_process
from dpi.errors import UserError
from dpi.evaluation import evaluate_split, is_flex_layout, load_rollouts, rollout_source
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.model.dpinet import set_precision
from dpi.model.original import read_original_stats
from dpi.simulator import LearnedSimulator
from tasks.checkpoints import load_original, load_task


def _model_and_env(cfg: DictConfig) -> tuple[torch.nn.Module, dict]:
    """The model to evaluate and the env config it was made for."""
    given = cfg.get("env")
    if Path(str(cfg.ckpt)).suffix != ".pth":
        task = load_task(cfg.ckpt, cfg.device)
        env = dict(task.hparams.env)
        if given is not None and given.name != env["name"]:
            raise UserError(
                f"env={given.name}: the checkpoint was trained on {env['name']} (leave env out: a "
                f"project checkpoint carries its env)"
            )
        return task.model, env
    if given is None:
        raise UserError(f"env: an original checkpoint ({cfg.ckpt}) needs env=<env> and its model settings")
    env = OmegaConf.to_container(given, resolve=True)
    data = _data(cfg, env)
    if is_flex_layout(data, cfg.split) and (data / "stat.h5").is_file():
        stats = read_original_stats(data / "stat.h5")
    else:
        stats = load_or_compute_stats(RolloutSet(split_paths(data, env["name"], "train")))
    model_args = {
        k: v
        for k, v in OmegaConf.to_container(cfg.model, resolve=True).items()
        if k not in ("_target_", "_partial_", "name", "features")
    }
    return load_original(cfg.ckpt, env, stats, model_args, cfg.device), env


def _data(cfg: DictConfig, env: dict) -> Path:
    return rollout_source(env, cfg.data, cfg.flex, str(cfg.reference_dir))


def evaluate(cfg: DictConfig) -> dict:
    setup_process(int(cfg.threads))
    model, env = _model_and_env(cfg)
    if cfg.get("precision") is not None:
        set_precision(model, cfg.precision)
    if cfg.get("contain") is not None:
        model.contain = bool(cfg.contain)  # read by the learned simulator
    data = _data(cfg, env)
    simulator = LearnedSimulator(model, neighbor_backend=cfg.neighbor_backend)
    rollouts = load_rollouts(env, data, cfg.split)
    result = evaluate_split(simulator, rollouts, cfg.get("max_rollouts"))
    result.update(env=model.scene.name, ckpt=str(cfg.ckpt), data=str(data), split=cfg.split)
    return result
