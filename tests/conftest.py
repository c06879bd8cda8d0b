"""Shared fixtures: the real config tree through Hydra's compose API, and the reference FleX data."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, open_dict

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
ENVS = ("fluidfall", "boxbath", "fluidshake", "ricegrip")
ORIGINAL_NAMES = {"fluidfall": "FluidFall", "boxbath": "BoxBath", "fluidshake": "FluidShake", "ricegrip": "RiceGrip"}

os.environ.setdefault("WANDB_MODE", "disabled")
torch.set_num_threads(1)


def reference_dir() -> Path:
    return Path(os.environ.get("DPI_REFERENCE", ROOT.parent / "shared" / "reference" / "dpi-net-flex"))


needs_reference = pytest.mark.skipif(not reference_dir().is_dir(),
                                     reason="reference FleX data not found (set DPI_REFERENCE)")


def compose_config(config_name: str, overrides: list[str], root: Path | None = None) -> DictConfig:
    """Compose a primary config as the entry point would, with all output under `root`."""
    extra = [f"paths.root_dir={root}"] if root is not None else []
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name, overrides=overrides + extra)
    if root is not None:
        with open_dict(cfg):
            cfg.paths.output_dir = str(root / "run")
    return cfg


@pytest.fixture(scope="session")
def imported_data(tmp_path_factory) -> Path:
    """The reference FleX rollouts of all four envs imported, valid also copied to train."""
    if not reference_dir().is_dir():
        pytest.skip("reference FleX data not found (set DPI_REFERENCE)")
    from dpi.io.import_dpinet import run_import

    root = tmp_path_factory.mktemp("imported")
    for env in ENVS:
        cfg = compose_config("import_dpinet", [f"env={env}", f"src={reference_dir() / f'data_{ORIGINAL_NAMES[env]}'}"],
                             root)
        run_import(cfg)
        shutil.copy(root / "data" / env / "valid.h5", root / "data" / env / "train.h5")
    return root / "data"
