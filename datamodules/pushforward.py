"""Pushforward samples (Brandstetter et al. 2022): the state at t as the model itself predicts it in k
steps (no gradient) from the true state at t - k, so that training sees the errors a rollout makes.

On a CPU the train loader makes them (`Pushforward` is its collate function), in a worker process
beside training when `num_workers` > 0: that takes this half of a training step off the training
process. The loader steps a copy of the model with the trained weights as they were `LAG` optimiser
steps before (`WeightSnapshots`): batch p of an epoch is pushed forward with the weights that trained
batch p - LAG (the first LAG + 1 batches with the epoch's first), so a worker can make a batch while
the previous one trains. The numbers do not depend on `num_workers`, and a resumed run draws what an
uninterrupted one would.
"""

from __future__ import annotations

import copy
import dataclasses
import multiprocessing

import torch

from dpi.errors import ConfigError
from dpi.graph.data import ParticleGraph
from dpi.simulator import LearnedSimulator
from dpi.state import FrameState, shape_state

LAG = 2  # optimiser steps; at 1 the worker waits on training (RiceGrip's recipe: 5.5 against 6.2 steps/s)


def check_pull(pull: float) -> float:
    if not isinstance(pull, (int, float)) or not 0.0 <= pull <= 1.0:
        raise ConfigError(f"task.pushforward_pull: expected a fraction in [0, 1], got {pull!r}")
    return float(pull)


def pulled_target(pushed: FrameState, now: FrameState, after: FrameState, pull: float) -> FrameState:
    """The truth's step from t to t + 1 taken from the pushed state at t, plus the fraction `pull` of
    the way back from the pushed state to the true one (rest positions too): 1 is the true state at
    t + 1, 0 the truth's step alone."""

    def target(pushed_x: torch.Tensor, now_x: torch.Tensor, after_x: torch.Tensor) -> torch.Tensor:
        return pushed_x + (after_x - now_x) + pull * (now_x - pushed_x)

    rest = None
    if after.rest_positions is not None:
        rest = target(pushed.rest_positions, now.rest_positions, after.rest_positions)
    return dataclasses.replace(
        after, positions=target(pushed.positions, now.positions, after.positions), rest_positions=rest
    )


@torch.no_grad()
def pushed_forward(
    simulator: LearnedSimulator, dataset, samples: list[tuple[int, int]], steps: list[int], pull: float = 1.0
):
    """The samples (rollout r, frame t) of `dataset` (a RolloutSamples) as one batch, each built from
    the simulator's prediction of frame t made in its `steps` steps from the true frame t - steps (or
    from the first frame a sample can start from), trained towards `pulled_target`. `pull` 1: the true
    frame t + 1 (the model learns to pull each particle back to its true place in one step); 0: the
    truth's step from t to t + 1 taken from the predicted frame t (a fluid's particles are
    interchangeable: where one of them drifted to is not in the graph); between, a part of the way back."""
    history, dt = dataset.history, simulator.scene.dt
    starts = [max(t - k, history) for (_, t), k in zip(samples, steps)]
    statics = [dataset.static(r) for r, _ in samples]
    structures = [structure for structure, _ in statics]
    params = torch.cat([p for _, p in statics])

    def shapes_at(i: int, k: int):
        return shape_state(dataset.frames(samples[i][0]), starts[i] + k, history, dt)

    states = simulator.unroll(
        structures,
        [dataset.states(r, start)[0] for (r, _), start in zip(samples, starts)],
        params,
        [t - start for (_, t), start in zip(samples, starts)],
        shapes_at,
    )
    if pull == 1.0:
        return dataset.batch_of(samples, states)
    pairs = [dataset.states(r, t) for r, t in samples]
    targets = [pulled_target(pushed, now, after, pull) for pushed, (now, after) in zip(states, pairs)]
    return dataset.batch_of(samples, states, targets=targets)


class WeightSnapshots:
    """A model's parameters at LAG + 1 points of training, in shared memory, each under its key (epoch,
    batch position): the training process publishes, the loader's processes wait for the key they
    need and load it. LAG + 1 slots suffice: while batch p is made, training can publish (e, p) at
    the latest, and (e, p - LAG) is the one batch p needs.

    Shapes: slots (LAG + 1, parameters), keys (LAG + 1, 2), latest_epoch (1,), stopped (1,).
    """

    def __init__(self, model: torch.nn.Module):
        count = sum(p.numel() for p in model.parameters())
        self.slots = torch.zeros(LAG + 1, count).share_memory_()
        self.keys = torch.full((LAG + 1, 2), -1, dtype=torch.long).share_memory_()
        self.latest_epoch = torch.full((1,), -1, dtype=torch.long).share_memory_()
        self.stopped = torch.zeros(1, dtype=torch.bool).share_memory_()
        self.changed = multiprocessing.get_context().Condition()

    def publish(self, model: torch.nn.Module, epoch: int, position: int) -> None:
        """The model's weights now, as the ones batch `position` of `epoch` starts training with."""
        with self.changed:
            slot = position % (LAG + 1)
            self.slots[slot] = torch.nn.utils.parameters_to_vector(p.detach() for p in model.parameters())
            self.keys[slot] = torch.tensor([epoch, position])
            self.latest_epoch[0] = max(int(self.latest_epoch[0]), epoch)
            self.changed.notify_all()

    def holds(self, epoch: int, position: int) -> bool:
        return torch.equal(self.keys[position % (LAG + 1)], torch.tensor([epoch, position]))

    def state_dict(self) -> dict[str, torch.Tensor]:
        """The published weights, kept in a checkpoint: the batches after it are pushed forward with
        weights published before it."""
        return {"slots": self.slots.clone(), "keys": self.keys.clone(), "latest_epoch": self.latest_epoch.clone()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        if state["slots"].shape != self.slots.shape:
            return  # another model's: loading its weights fails next, with Lightning's error
        with self.changed:
            self.slots.copy_(state["slots"])
            self.keys.copy_(state["keys"])
            self.latest_epoch.copy_(state["latest_epoch"])
            self.changed.notify_all()

    def stop(self) -> None:
        """Training ended: waiting loaders give up (their batches are not used)."""
        with self.changed:
            self.stopped[0] = True
            self.changed.notify_all()

    def load_into(self, model: torch.nn.Module, epoch: int, position: int, wait: bool) -> None:
        """Copy the weights of (epoch, position) into `model`, waiting for them where `wait`. A batch of an
        epoch training has left (one made ahead of a limit on the epoch's batches) is not waited for."""
        key = torch.tensor([epoch, position])
        slot = position % (LAG + 1)

        def ready() -> bool:
            return torch.equal(self.keys[slot], key) or int(self.latest_epoch[0]) > epoch or bool(self.stopped[0])

        with self.changed:
            if not wait and not ready():
                raise RuntimeError(f"pushforward: weights of epoch {epoch} batch {position} were never published")
            self.changed.wait_for(ready)
            if torch.equal(self.keys[slot], key):
                torch.nn.utils.vector_to_parameters(self.slots[slot].clone(), model.parameters())


class Pushforward:
    """The train loader's collate function: a batch of samples (epoch, batch position, rollout, t),
    each pushed forward by 0..`max_steps` steps (uniformly, drawn from (seed, epoch, position), so
    the same in any process) with a copy of `model` loaded with the weights that trained batch
    position - LAG. Training reports each epoch's start and each batch it trained (the batch carries
    its `epoch` and `position`), which publishes the weights the next batch starts with, and its end."""

    def __init__(self, model: torch.nn.Module, dataset, max_steps: int, seed: int, in_workers: bool, pull: float = 1.0):
        self.pull = check_pull(pull)
        self.model = copy.deepcopy(model).requires_grad_(False)
        self.simulator = LearnedSimulator(self.model, dataset.builder)
        self.snapshots = WeightSnapshots(model)
        self.dataset, self.max_steps, self.seed, self.in_workers = dataset, int(max_steps), int(seed), in_workers

    def __call__(self, items: list[tuple[int, int, int, int]]) -> ParticleGraph:
        epoch, position = items[0][0], items[0][1]
        self.snapshots.load_into(self.model, epoch, max(position - LAG, 0), wait=self.in_workers)
        draws = torch.Generator().manual_seed(hash((self.seed, epoch, position)))
        steps = torch.randint(0, self.max_steps + 1, (len(items),), generator=draws).tolist()
        batch = pushed_forward(self.simulator, self.dataset, [(r, t) for _, _, r, t in items], steps, self.pull)
        batch.epoch, batch.position = epoch, position
        return batch

    def epoch_started(self, model: torch.nn.Module, epoch: int, position: int = 0) -> None:
        """Training starts `epoch` at batch `position` (> 0 resuming mid-epoch): the weights the next
        batches need that no checkpoint restored are published as the model's now."""
        for before in range(max(position - LAG, 0), position + 1):
            if not self.snapshots.holds(epoch, before):
                self.snapshots.publish(model, epoch, before)

    def batch_trained(self, model: torch.nn.Module, batch: ParticleGraph) -> None:
        self.snapshots.publish(model, batch.epoch, batch.position + 1)

    def training_ended(self) -> None:
        self.snapshots.stop()
