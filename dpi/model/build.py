"""A model from its config: the one place a model config becomes a network for a scene."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hydra.utils import instantiate
from torch import nn

from dpi.scene import SCENE_KEYS, Scene

# where checkpoints and reports written before the package stopped re-exporting name the models
MOVED = {
    "dpi.model.DPINet": "dpi.model.dpinet.DPINet",
    "dpi.model.ConstantVelocity": "dpi.model.baselines.ConstantVelocity",
}


def build_model(model: Mapping[str, Any], scene: Scene, stats: dict, velocity_noise: float = 0.0) -> nn.Module:
    """Instantiate `model` (a config with `_target_`) for `scene` with the train statistics.

    The config's `SCENE_KEYS` (roots, hierarchy) are already in `scene` (`Scene.for_model`)."""
    network = {k: v for k, v in model.items() if k not in SCENE_KEYS and k != "_partial_"}
    network["_target_"] = MOVED.get(network["_target_"], network["_target_"])
    # Called as a partial: Hydra would turn a `scene` argument into a config.
    return instantiate({**network, "_partial_": True})(scene=scene, stats=stats, velocity_noise=velocity_noise)
