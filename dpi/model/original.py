"""Original DPI-Net release: its checkpoints (state_dicts) and its `stat.h5` normalisation files."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import torch

from dpi.errors import UserError
from dpi.model.dpinet import DPINet
from dpi.scene import SCENE_KEYS, Scene

# original key prefix -> ours, for stage i and the predictors
STAGE_KEYS = {
    "particle_encoder_list.{i}.model.": "stages.{stage}.particle_encoder.",
    "relation_encoder_list.{i}.model.": "stages.{stage}.relation_encoder.",
    "relation_propagator_list.{i}.linear.": "stages.{stage}.relation_propagator.",
    "particle_propagator_list.{i}.linear.": "stages.{stage}.particle_propagator.",
}
HEAD_KEYS = {"fluid_particle_predictor.": "fluid_head.", "rigid_particle_predictor.": "rigid_head.predictor."}


def read_original_stats(path: str | Path) -> dict[str, dict]:
    """`stat.h5` (rows: dimensions; columns: mean, std, count) as project statistics.

    In plastic scenes the 6 rows are [rest xyz, actual xyz].
    """
    try:
        with h5py.File(path, "r") as f:
            tables = {name: f[name][()] for name in ("positions", "velocities")}
    except (OSError, KeyError) as error:
        raise UserError(f"{path}: expected an original stat.h5 with positions and velocities: {error}") from None
    stats = {}
    for name, table in tables.items():
        quantity = {"positions": "position", "velocities": "velocity"}[name]
        std = [float(s) if s > 0 else 1.0 for s in table[:, 1]]
        blocks = (
            {quantity: slice(-3, None)} if len(table) == 3 else {f"rest_{quantity}": slice(0, 3), quantity: slice(3, 6)}
        )
        for key, rows in blocks.items():
            stats[key] = {"mean": table[rows, 0].tolist(), "std": std[rows], "count": float(table[0, 2])}
    return stats


def convert_state_dict(original: Mapping[str, torch.Tensor], stage_names: list[str]) -> dict[str, torch.Tensor]:
    """Rename an original state_dict's keys to this DPINet's; predictors absent here are dropped."""
    converted = {}
    for key, value in original.items():
        for old, new in HEAD_KEYS.items():
            if key.startswith(old):
                converted[new + key[len(old) :]] = value
        for i, stage in enumerate(stage_names):
            for old, new in STAGE_KEYS.items():
                prefix = old.format(i=i)
                if key.startswith(prefix):
                    converted[new.format(stage=stage) + key[len(prefix) :]] = value
    return converted


def load_original_checkpoint(path: str | Path, env: Mapping[str, Any], stats: dict, **model_args: Any) -> DPINet:
    """A DPINet (features `original`) carrying the weights of an original release checkpoint."""
    try:
        original = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several kinds for a bad file
        raise UserError(f"ckpt={path}: not a loadable state_dict: {error}") from None
    scene = Scene.for_model(env, model_args)
    network_args = {k: v for k, v in model_args.items() if k not in SCENE_KEYS}
    model = DPINet(scene, stats, **{**network_args, "features": "original"})
    weights = convert_state_dict(original, [spec.name for spec in model.specs])
    own = {k for k in model.state_dict() if not k.startswith("featurizer.")}
    missing, shapes = own - set(weights), []
    for key in own & set(weights):
        if model.state_dict()[key].shape != weights[key].shape:
            shapes.append(f"{key} {tuple(weights[key].shape)} vs {tuple(model.state_dict()[key].shape)}")
    if missing or shapes:
        problem = f"missing {sorted(missing)[:3]}" if missing else f"shape mismatch {shapes[:2]}"
        raise UserError(f"ckpt={path}: does not fit env {model.scene.name} with these model settings: {problem}")
    model.load_state_dict({k: v for k, v in weights.items() if k in own}, strict=False)
    return model.eval()
