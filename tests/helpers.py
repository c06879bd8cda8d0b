"""What several test files share: the real config tree through Hydra's compose API, tiny models and
rollouts, and where the optional FleX reference data is."""

from __future__ import annotations

import os
import time
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf, open_dict
from torch_geometric.data import Data

from datamodules.rollouts import RolloutSamples
from dpi.graph.batched import StructureBatch, build_batch
from dpi.graph.builder import GraphBuilder, RolloutStructure
from dpi.graph.data import NodeType
from dpi.io.rollouts import Rollout, RolloutSet
from dpi.io.stats import load_or_compute_stats
from dpi.model.dpinet import DPINet
from dpi.scene import Scene
from dpi.state import FrameState

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
ENVS = ("fluidfall", "boxbath", "fluidshake", "ricegrip")
ORIGINAL_NAMES = {"fluidfall": "FluidFall", "boxbath": "BoxBath", "fluidshake": "FluidShake", "ricegrip": "RiceGrip"}
TINY = {"particle_hidden": 16, "relation_hidden": 16, "effect": 16}


def reference_dir() -> Path:
    """The original release's FleX rollouts and checkpoint (`$DPI_REFERENCE`); the tests that need them skip
    without."""
    return Path(os.environ.get("DPI_REFERENCE", ROOT / "data" / "flex"))


needs_reference = pytest.mark.skipif(
    not reference_dir().is_dir(), reason="reference FleX data not found (set DPI_REFERENCE)"
)


def compose_config(
    config_name: str, overrides: list[str], root: Path | None = None, return_hydra_config: bool = False
) -> DictConfig:
    """Compose a primary config as the entry point would, with all output under `root`."""
    extra = [f"paths.root_dir={root}"] if root is not None else []
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name, overrides=overrides + extra, return_hydra_config=return_hydra_config)
    if root is not None:
        with open_dict(cfg):
            cfg.paths.output_dir = str(root / "run")
    return cfg


def env_of(env: str) -> dict:
    return OmegaConf.to_container(compose_config("train", [f"env={env}"]).env, resolve=True)


def tiny_model(env: str, data: Path, **args) -> DPINet:
    """A 16-wide DPINet for `env` with the statistics of `data`'s train split."""
    stats = load_or_compute_stats(RolloutSet([data / env / "train.h5"]))
    torch.manual_seed(0)
    cfg_env = env_of(env)
    return DPINet(Scene.for_model(cfg_env, {"roots": cfg_env["roots"]}), stats, **{**TINY, **args})


def samples_for(model: DPINet, data: Path, env: str) -> RolloutSamples:
    return RolloutSamples(RolloutSet([data / env / "valid.h5"]), GraphBuilder(model.scene, **model.graph_settings))


def one_graph(
    builder: GraphBuilder, structure: RolloutStructure, state: FrameState, params: torch.Tensor | None = None
):
    """The graph of one state, as a dataset item (no `batch`); params (1, P), zeros where not given."""
    if params is None:
        params = torch.zeros(1, len(builder.scene.physical_params))
    return build_batch(builder, StructureBatch.of([structure]), [state], params, collated=False)


NODE_KEYS = ("pos", "vel", "rest_pos", "rest_vel", "target_pos", "node_type", "material")


def graph_part(batch, k: int) -> Data:
    """Graph k of a batch: its node rows of NODE_KEYS and its relations, numbered as in the graph."""
    first, end = int(batch.ptr[k]), int(batch.ptr[k + 1])
    mine = (batch.edge_index[1] >= first) & (batch.edge_index[1] < end)
    part = {key: batch[key][first:end] for key in NODE_KEYS if key in batch}
    return Data(**part, edge_index=batch.edge_index[:, mine] - first, relation_type=batch.relation_type[mine])


def make_rollout(frames=5, particles=7, shapes=2, seed=0) -> Rollout:
    """A random rollout of a rigid object (3 particles) and a fluid, with `shapes` boxes."""
    rng = np.random.default_rng(seed)
    rollout = Rollout(
        positions=rng.random((frames, particles, 3), dtype=np.float32),
        material=np.array([1] * 3 + [0] * (particles - 3), np.int8),
        instance=np.array([0] * 3 + [1] * (particles - 3), np.int32),
        clusters=np.array([0, 1, 1] + [-1] * (particles - 3), np.int32),
        attrs={"seed": seed, "viscosity": 0.5},
    )
    if shapes:
        rollout.shape_positions = rng.random((frames, shapes, 3), dtype=np.float32)
        rollout.shape_quats = np.tile(np.array([0, 0, 0, 1], np.float32), (frames, shapes, 1))
        rollout.shape_half_extents = np.full((shapes, 3), 0.1, np.float32)
    return rollout


def write_flex_layout(rollouts: list[Rollout], folder: Path, dt: float, split: str = "valid") -> Path:
    """Fluid rollouts written in the original release's per-frame layout (`<folder>/<split>/<r>/<t>.h5`)."""
    import h5py

    for index, rollout in enumerate(rollouts):
        rollout_dir = folder / split / str(index)
        rollout_dir.mkdir(parents=True)
        velocities = rollout.particle_velocities(dt)
        for t in range(rollout.num_frames):
            with h5py.File(rollout_dir / f"{t}.h5", "w") as f:
                f["positions"], f["velocities"] = rollout.positions[t], velocities[t]
    return folder


class Diverging(torch.nn.Module):
    """Predicts a velocity that doubles its exponent every step: overflows to inf within a few steps."""

    def __init__(self, model):
        super().__init__()
        self.scene, self.normalizer, self.calls = model.scene, model.normalizer, 0

    def forward(self, graph):
        self.calls += 1
        particles = int((graph.node_type == NodeType.PARTICLE).sum())
        return torch.full((particles, 3), 10.0).pow(2**self.calls)  # float32: inf from 1e64


class Hold(pl.Callback):
    """Holds a run so that a test can kill it there: before the training batch that starts at global
    step `step`, or at the first batch of validation number `validation` (the sanity check not counted),
    after its rollouts. It writes the file `marker` and waits."""

    def __init__(self, marker: str, step: int | None = None, validation: int | None = None):
        self.marker, self.step, self.validation, self.validations = Path(marker), step, validation, 0

    def _hold(self) -> None:
        self.marker.touch()
        time.sleep(600)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.step:
            self._hold()

    def on_validation_batch_start(self, trainer, pl_module, batch, batch_idx, dataloader_idx=0) -> None:
        if trainer.sanity_checking or batch_idx != 0:
            return
        self.validations += 1
        if self.validations == self.validation:
            self._hold()
