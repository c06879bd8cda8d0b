"""The project's Hydra config tree, composed in-process (for library code that needs a config as an
entry point would compose it: benchmarks, reports)."""

from __future__ import annotations

from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

CONF_DIR = Path(str(files("dpi.conf")))  # conf/ of a checkout, or the installed package's copy


def compose_config(config_name: str, overrides: Sequence[str] = ()) -> DictConfig:
    """A primary config (`train`, `evaluate`, ...) with Hydra overrides, as `python -m dpi.<name>` composes it."""
    if GlobalHydra.instance().is_initialized():  # inside an entry point: every one searches this package's conf
        return compose(config_name, overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name, overrides=list(overrides))


def env_config(name: str, overrides: Sequence[str] = ()) -> dict:
    """An env's config as `conf/env/<name>.yaml` has it, resolved. Overrides as `env.<key>=<value>`."""
    return OmegaConf.to_container(compose_config("train", [f"env={name}", *overrides]).env, resolve=True)
