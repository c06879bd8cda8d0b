"""RolloutDataModule: (rollout, t) samples of rollout files as batched interaction graphs."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import lightning.pytorch as pl
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from datamodules.packing import PackInWorkers, UnpackingDataLoader
from datamodules.pushforward import Pushforward
from dpi.errors import RolloutFileError
from dpi.graph.batched import StructureBatch, build_batch
from dpi.graph.builder import GraphBuilder, RolloutStructure
from dpi.graph.data import ParticleGraph
from dpi.graph.neighbors import DEFAULT_BACKEND
from dpi.io.rollouts import RolloutSet, StoredRollout, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.scene import Scene
from dpi.state import FrameState, read_states


class RolloutSamples(Dataset):
    """Every (rollout, t) with t = H .. T-2 of a split, as a ParticleGraph with targets at t + 1."""

    def __init__(self, rollouts: RolloutSet, builder: GraphBuilder):
        self.rollouts = rollouts
        self.builder = builder
        self.history = builder.scene.history
        self.index = [(r, t) for r in range(len(rollouts)) for t in range(self.history, self._num_frames(r) - 1)]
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
                rf.frames(i, "positions", 0, 1)[0],
                rf.static(i, "material"),
                rf.static(i, "instance"),
                rf.static(i, "clusters"),
                rf.static(i, "shape_half_extents"),
                where=where,
            )
            self._statics[rollout] = structure, self.builder.physical_params(rf.rollout_attrs(i), where=where)
        return self._statics[rollout]

    def structure(self, rollout: int) -> RolloutStructure:
        return self.static(rollout)[0]

    def __getitem__(self, item: int) -> ParticleGraph:
        """Sample `item` as a graph of its own (a dataset item, which `Batch.from_data_list` collates)."""
        return self.batch_of([self.index[item]], collated=False)

    def batch_of(
        self,
        samples: list[tuple[int, int]],
        states: list[FrameState] | None = None,
        collated: bool = True,
        targets: list[FrameState] | None = None,
    ) -> ParticleGraph:
        """Samples (rollout r, frame t) as one batch built together, with the true states at t + 1 as
        targets; from `states` (one per sample, e.g. pushed forward) instead of the true states at t,
        and to `targets` instead of the true states at t + 1, where given."""
        if states is None or targets is None:  # read once, only where needed
            pairs = [self.states(r, t) for r, t in samples]
            states = [now for now, _ in pairs] if states is None else states
            targets = [after for _, after in pairs] if targets is None else targets
        statics = [self.static(r) for r, _ in samples]
        graph_attrs = {"rollout": [r for r, _ in samples], "frame": [t for _, t in samples]}
        if collated:
            graph_attrs = {key: torch.tensor(values) for key, values in graph_attrs.items()}
        else:
            graph_attrs = {key: values[0] for key, values in graph_attrs.items()}
        return build_batch(
            self.builder,
            StructureBatch.of([structure for structure, _ in statics]),
            states,
            torch.cat([params for _, params in statics]),
            targets,
            collated=collated,
            **graph_attrs,
        )

    def frames(self, rollout: int) -> StoredRollout:
        rf, i = self.rollouts.locate(rollout)
        return rf.view(i)

    def states(self, rollout: int, t: int) -> tuple[FrameState, FrameState]:
        """The state at t (with H past velocities) and the state at t + 1."""
        return read_states(self.frames(rollout), t, self.history, self.rollouts.dt, self.builder.scene.has_plastic)


class TrueBatches:
    """A loader's collate function without pushforward: sample numbers of a RolloutSamples as one batch."""

    def __init__(self, samples: RolloutSamples):
        self.samples = samples

    def __call__(self, items: list[int]) -> ParticleGraph:
        return self.samples.batch_of([self.samples.index[i] for i in items])


class EpochShuffle(Sampler[int]):
    """A shuffled order per epoch that depends only on (seed, epoch), so a resumed run sees the batches
    the uninterrupted run saw. Lightning calls `set_epoch`; `resume = (epoch, items)` leaves out that
    epoch's first `items` (trained before the checkpoint the run resumed from).

    The orders are those of a DataLoader shuffling with a generator seeded with `seed`: per epoch it
    draws its workers' base seed (once in all with persistent workers) and two permutations. `tagged`
    yields (epoch, place in the epoch's order, item) instead of items."""

    def __init__(self, size: int, seed: int, persistent_workers: bool, tagged: bool = False):
        self.size, self.seed, self.persistent_workers, self.tagged = size, seed, persistent_workers, tagged
        self.epoch = 0
        self.resume: tuple[int, int] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.size

    def __iter__(self):
        generator = torch.Generator().manual_seed(self.seed)
        for epoch in range(self.epoch + 1):
            if epoch == 0 or not self.persistent_workers:
                torch.empty((), dtype=torch.int64).random_(generator=generator)
            order = torch.randperm(self.size, generator=generator)
            torch.randperm(self.size, generator=generator)  # RandomSampler's draw for a remainder (of none)
        skip = self.resume[1] if self.resume is not None and self.resume[0] == self.epoch else 0
        places = list(enumerate(order.tolist()))[skip:]
        if self.tagged:
            return iter([(self.epoch, place, item) for place, item in places])
        return iter([item for _, item in places])


class SampleKeys(Dataset):
    """A RolloutSamples' (rollout, t) pairs by tagged items of EpochShuffle, for a collate function that
    builds the graphs (Pushforward). Shapes: (epoch, place, item) -> (epoch, batch position, rollout, t)."""

    def __init__(self, samples: RolloutSamples, batch_size: int):
        self.samples, self.batch_size = samples, batch_size

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, key: tuple[int, int, int]) -> tuple[int, int, int, int]:
        epoch, place, item = key
        return (epoch, place // self.batch_size, *self.samples.index[item])


class RolloutDataModule(pl.LightningDataModule):
    """Train and valid splits of `<data_dir>/<env>/` as batches of ParticleGraphs.

    `scene` is the model's (`Scene.for_model`) and `graph_settings` the model's `graph_settings`, so the
    graphs are the ones the model is built for. Normalisation statistics come from the train split
    only (`self.stats`).
    """

    def __init__(
        self,
        data_dir: str,
        scene: Scene,
        graph_settings: Mapping[str, Any] | None = None,
        neighbor_backend: str = DEFAULT_BACKEND,
        batch_size: int = 4,
        num_workers: int = 0,
        seed: int = 0,
    ):
        super().__init__()
        self.data_dir = str(data_dir)
        self.scene = scene
        self.builder = GraphBuilder(self.scene, neighbor_backend, seed=seed, **dict(graph_settings or {}))
        self.batch_size = int(batch_size)
        self.num_workers = int(num_workers)
        self.seed = int(seed)
        self.rollouts: dict[str, RolloutSet] = {}
        self.datasets: dict[str, RolloutSamples] = {}
        self.stats: dict[str, dict] | None = None
        self.pushforward: Pushforward | None = None
        self.resume: tuple[int, int] | None = None  # (epoch, batches trained) of the checkpoint resumed from

    def state_dict(self) -> dict[str, int]:
        """Where training is in its epoch, kept in each checkpoint: a run resumed from one written
        mid-epoch goes on with the batches the uninterrupted run trained next."""
        trainer = self.trainer
        if trainer is None or trainer.state.fn != "fit" or trainer.world_size > 1:
            return {}  # several processes split the order after EpochShuffle: they restart the epoch's
        epoch = trainer.fit_loop.epoch_progress.current.started - 1  # current_epoch moves on at its end
        return {"epoch": epoch, "batches_trained": trainer.fit_loop.epoch_loop.batch_progress.current.completed}

    def resume_position(self, epoch: int) -> int:
        """Batches of `epoch` trained before the checkpoint this run resumed from."""
        return self.resume[1] if self.resume is not None and self.resume[0] == epoch else 0

    def load_state_dict(self, state: dict[str, int]) -> None:
        if state:
            self.resume = (int(state["epoch"]), int(state["batches_trained"]))

    def setup(self, stage: str | None = None) -> None:
        if self.datasets:
            return
        for split in ("train", "valid"):
            rollouts = RolloutSet(split_paths(self.data_dir, self.scene.name, split))
            if rollouts.env != self.scene.name:
                raise RolloutFileError(
                    f"{rollouts.paths[0]}: attribute env: expected {self.scene.name!r}, got {rollouts.env!r}"
                )
            if abs(rollouts.dt - self.scene.dt) > 1e-9:
                raise RolloutFileError(
                    f"{rollouts.paths[0]}: attribute dt: expected {self.scene.dt} (env.dt), got {rollouts.dt}"
                )
            self.rollouts[split] = rollouts
        # Recomputing the statistics reads (and so checks) every train rollout; valid is checked here.
        self.stats = load_or_compute_stats(self.rollouts["train"])
        self.rollouts["valid"].validate()
        self.datasets = {split: RolloutSamples(r, self.builder) for split, r in self.rollouts.items()}
        for dataset in self.datasets.values():  # a scene the model cannot build (roots) fails here, at start
            if len(dataset.rollouts):
                dataset.static(0)
                dataset.rollouts.close()  # reopened in each worker

    def _loader(self, items: Dataset | range, collate: Callable[[list], Any], sampler: Sampler | None) -> DataLoader:
        """Batches of `items` made by `collate`, in the workers where there are any (one buffer each)."""
        return UnpackingDataLoader(
            items,
            batch_size=self.batch_size,
            collate_fn=PackInWorkers(collate),
            sampler=sampler,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            generator=torch.Generator().manual_seed(self.seed),
        )

    def push_forward(self, model: torch.nn.Module, max_steps: int, pull: float = 1.0) -> Pushforward:
        """Train batches from now on are pushed forward by up to `max_steps` steps of (a copy of) the CPU
        model `model`, in the loader (its workers where `num_workers` > 0); training publishes its
        weights to the returned Pushforward's snapshots (datamodules/pushforward.py); `pull` as there."""
        train = self.datasets["train"]
        self.pushforward = Pushforward(model, train, max_steps, self.seed, self.num_workers > 0, pull)
        return self.pushforward

    def train_dataloader(self) -> DataLoader:
        dataset = self.datasets["train"]
        # keyed samples with pushforward, so the same pushforward steps are drawn whatever the workers
        keyed = self.pushforward is not None
        sampler = EpochShuffle(len(dataset), self.seed, self.num_workers > 0 and not keyed, tagged=keyed)
        if self.resume is not None:
            sampler.resume = (self.resume[0], self.resume[1] * self.batch_size)
        if not keyed:
            return self._loader(range(len(dataset)), TrueBatches(dataset), sampler)
        return self._loader(SampleKeys(dataset, self.batch_size), self.pushforward, sampler)

    def val_dataloader(self) -> DataLoader:
        dataset = self.datasets["valid"]
        return self._loader(range(len(dataset)), TrueBatches(dataset), sampler=None)
