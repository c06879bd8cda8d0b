"""Fixtures: tiny simulated data of every env (always), and the FleX reference rollouts (where present)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import torch

from dpi.io.flex import run_import
from dpi.sim.generation import generate
from dpi.sim.scenes import shape_extents_of
from tests.helpers import ENVS, ORIGINAL_NAMES, compose_config, reference_dir

os.environ.setdefault("WANDB_MODE", "disabled")
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def simulated_data(tmp_path_factory) -> Path:
    """Four simulated rollouts of each env (2 train, 2 valid), as `dpi.generate` writes them."""
    root = tmp_path_factory.mktemp("simulated")
    for env in ENVS:
        cfg = compose_config(
            "generate", [f"env={env}", "generate.n_rollouts=4", "generate.valid_fraction=0.5", "seed=7"], root
        )
        generate(cfg)
    return root / "data"


@pytest.fixture(scope="session")
def imported_data(tmp_path_factory) -> Path:
    """The reference FleX rollouts of all four envs imported, valid also copied to train."""
    if not reference_dir().is_dir():
        pytest.skip("reference FleX data not found (set DPI_REFERENCE)")
    root = tmp_path_factory.mktemp("imported")
    for env in ENVS:
        cfg = compose_config(
            "import_flex", [f"env={env}", f"src={reference_dir() / f'data_{ORIGINAL_NAMES[env]}'}"], root
        )
        run_import(cfg, shape_extents_of(env))
        shutil.copy(root / "data" / env / "valid.h5", root / "data" / env / "train.h5")
    return root / "data"
