"""RolloutDataModule: (rollout, t) samples of rollout files as batched interaction graphs."""
from __future__ import annotations

from typing import Any, Mapping

import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import Dataset
from torch_geometric.loader import DataLoader

from dpi.errors import RolloutFileError
from dpi.graph.builder import FrameState, GraphBuilder, RolloutStructure
from dpi.graph.data import ParticleGraph
from dpi.io.rollouts import RolloutSet, split_paths, step_velocities
from dpi.io.stats import load_or_compute_stats
from dpi.scene import Scene


class RolloutSamples(Dataset):
    """Every (rollout, t) with t = H .. T-2 of a split, as a ParticleGraph with targets at t + 1."""

    def __init__(self, rollouts: RolloutSet, builder: GraphBuilder):
        self.rollouts = rollouts
        self.builder = builder
        self.history = builder.scene.history
        self.index = [(r, t) for r in range(len(rollouts))
                      for t in range(self.history, self._num_frames(r) - 1)]
        self._statics: dict[int, tuple[RolloutStructure, torch.Tensor]] = {}
        rollouts.close()  # reopened in each worker

    def _num_frames(self, rollout: int) -> int:
        rf, i = self.rollouts.locate(rollout)
        return rf.num_frames(i)

    def __len__(self) -> int:
        return len(self.index)

    def static(self, rollout: int) -> tuple[RolloutStructure, torch.Tensor]:
        """What is fixed over a rollout, read once: its structure and physical parameters (1, P)."""
        if rollout not in self._statics:
            rf, i = self.rollouts.locate(rollout)
            where = f"{rf.path}: rollout {i:05d}"
            structure = self.builder.structure(
                rf.frames(i, "positions", 0, 1)[0], rf.static(i, "material"), rf.static(i, "instance"),
                rf.static(i, "clusters"), rf.static(i, "shape_half_extents"), where=where)
            self._statics[rollout] = structure, self.builder.physical_params(rf.rollout_attrs(i), where=where)
        return self._statics[rollout]

    def structure(self, rollout: int) -> RolloutStructure:
        return self.static(rollout)[0]

    def __getitem__(self, item: int) -> ParticleGraph:
        rollout, t = self.index[item]
        state, target = self.states(rollout, t)
        structure, params = self.static(rollout)
        return self.builder.graph(structure, state, target, rollout=rollout, frame=t, params=params)

    def states(self, rollout: int, t: int) -> tuple[FrameState, FrameState]:
        """The state at t (with H past velocities) and the state at t + 1."""
        rf, i = self.rollouts.locate(rollout)
        h, dt = self.history, rf.dt

        def window(name: str) -> torch.Tensor:
            """(H + 2, ..., 3) velocities of frames t-H .. t+1 and (2, ..., 3) positions of t, t+1."""
            lo = max(t - h - 1, 0)
            frames = rf.frames(i, name, lo, t + 2)
            if t - h - 1 < 0:  # frame 0 has no predecessor: v_0 = 0
                frames = np.concatenate([frames[:1], frames])
            return torch.from_numpy(np.diff(frames, axis=0) / dt), torch.from_numpy(frames[-2:])

        velocities, positions = window("positions")
        if rf.has(i, "velocities"):
            velocities = torch.from_numpy(rf.frames(i, "velocities", t - h, t + 2))
        if rf.has(i, "shape_positions"):
            # the shapes' motion over steps t-H .. t (dpi.io.rollouts.step_velocities); a target's is not read
            frames = rf.frames(i, "shape_positions", t - h, t + 2)
            shape_motion = torch.from_numpy(step_velocities(frames, dt)[:-1])
            shape_positions = torch.from_numpy(frames[-2:])
            shape_quats = torch.from_numpy(rf.frames(i, "shape_quats", t, t + 2))
        else:
            shape_motion, shape_positions, shape_quats = torch.zeros(h + 1, 0, 3), torch.zeros(2, 0, 3), torch.zeros(2, 0, 4)
        rest = window("rest_positions") if self.builder.scene.has_plastic else None

        def state(k: int) -> FrameState:
            return FrameState(
                positions=positions[k], velocities=velocities[k:k + h + 1].transpose(0, 1),
                shape_positions=shape_positions[k], shape_velocities=shape_motion.transpose(0, 1),
                shape_quats=shape_quats[k],
                rest_positions=None if rest is None else rest[1][k],
                rest_velocities=None if rest is None else rest[0][k:k + h + 1].transpose(0, 1),
            )

        return state(0), state(1)


class RolloutDataModule(pl.LightningDataModule):
    """Train and valid splits of `<data_dir>/<env>/` as batches of ParticleGraphs.

    Normalisation statistics come from the train split only (`self.stats`).
    """

    def __init__(self, data_dir: str, env: Mapping[str, Any], roots: int, hierarchy: bool = True,
                 hierarchy_all: bool = False, relations: str = "radius", max_particles: int | None = None,
                 neighbor_backend: str = "kdtree", batch_size: int = 4, num_workers: int = 0, seed: int = 0):
        super().__init__()
        self.data_dir = str(data_dir)
        self.scene = Scene.from_config(env).with_hierarchy(int(roots), bool(hierarchy), bool(hierarchy_all))
        self.builder = GraphBuilder(self.scene, neighbor_backend, seed=seed, relations=relations,
                                    max_particles=max_particles)
        self.batch_size = int(batch_size)
        self.num_workers = int(num_workers)
        self.seed = int(seed)
        self.rollouts: dict[str, RolloutSet] = {}
        self.datasets: dict[str, RolloutSamples] = {}
        self.stats: dict[str, dict] | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        for split in ("train", "valid"):
            rollouts = RolloutSet(split_paths(self.data_dir, self.scene.name, split))
            if rollouts.env != self.scene.name:
                raise RolloutFileError(f"{rollouts.paths[0]}: attribute env: expected {self.scene.name!r}, "
                                       f"got {rollouts.env!r}")
            if abs(rollouts.dt - self.scene.dt) > 1e-9:
                raise RolloutFileError(f"{rollouts.paths[0]}: attribute dt: expected {self.scene.dt} (env.dt), "
                                       f"got {rollouts.dt}")
            self.rollouts[split] = rollouts
        # Recomputing the statistics reads (and so checks) every train rollout; valid is checked here.
        self.stats = load_or_compute_stats(self.rollouts["train"])
        self.rollouts["valid"].validate()
        self.datasets = {split: RolloutSamples(r, self.builder) for split, r in self.rollouts.items()}

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        generator = torch.Generator().manual_seed(self.seed)
        return DataLoader(self.datasets[split], batch_size=self.batch_size, shuffle=shuffle,
                          num_workers=self.num_workers, persistent_workers=self.num_workers > 0,
                          generator=generator)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("valid", shuffle=False)
