"""Models from checkpoints: the project's Lightning checkpoints and the original release's state_dicts."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from dpi import pretrained
from dpi.errors import UserError
from dpi.io.atomic import atomic_path
from dpi.model.original import load_original_checkpoint
from tasks.dynamics import DynamicsTask

# What rebuilds and runs the model (weights, env, model settings, statistics): no optimiser or loop state.
KEPT = ("state_dict", "hyper_parameters", "hparams_name", "pytorch-lightning_version", "epoch", "global_step")


def load_task(path: str | Path, device: str = "cpu") -> DynamicsTask:
    """A project checkpoint (`.ckpt`, or `pretrained:<name>`: one the package ships): the task with its
    env, model and statistics, on `device`."""
    path = pretrained.resolve(path)
    if not path.is_file():
        raise UserError(f"ckpt={path}: no such file")
    try:
        task = DynamicsTask.load_from_checkpoint(path, map_location=device)
    except Exception as error:  # Lightning raises several kinds for a foreign file
        raise UserError(f"ckpt={path}: not a project checkpoint: {error}") from None
    return task.eval()


def ship_checkpoint(checkpoint: str | Path, path: Path) -> Path:
    """Write `checkpoint` to `path` with only what loading it needs (`KEPT`): a checkpoint to ship."""
    full = torch.load(checkpoint, map_location="cpu", weights_only=False)
    with atomic_path(path) as tmp:
        torch.save({key: full[key] for key in KEPT if key in full}, tmp)
    return path


def load_original(
    path: str | Path, env: Mapping[str, Any], stats: dict, model_args: Mapping[str, Any], device: str = "cpu"
) -> torch.nn.Module:
    """An original release checkpoint (`.pth`) in a DPINet built from `env` and `model_args`."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"ckpt={path}: no such file")
    return load_original_checkpoint(path, env, stats, **model_args).to(device)
