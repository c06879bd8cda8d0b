"""DynamicsTask: one-step training of a dynamics model, with open-loop rollouts at validation."""

from __future__ import annotations

import math
from typing import Any

import lightning.pytorch as pl
import torch
from torch_geometric.utils import scatter

from datamodules.pushforward import Pushforward, check_pull, pushed_forward
from dpi.errors import ConfigError
from dpi.evaluation import evaluate_split
from dpi.graph.data import NodeType, ParticleGraph, RelationType
from dpi.model.baselines import ConstantVelocity
from dpi.model.build import build_model
from dpi.scene import Scene
from dpi.simulator import LearnedSimulator

LR_SCHEDULES = ("plateau", "exponential")


def add_input_noise(graph: ParticleGraph, std: float, dt: float) -> ParticleGraph:
    """Random-walk noise on the particles' velocity history (std `std` at the last frame), carried into
    their positions at t, as in GNS; targets then point from the noisy to the true next position."""
    particles = graph.node_type == NodeType.PARTICLE
    frames = graph.vel.shape[1]
    walk = (torch.randn_like(graph.vel[particles]) * (std / math.sqrt(frames))).cumsum(1)
    graph.vel = graph.vel.index_put((particles,), graph.vel[particles] + walk)
    graph.pos = graph.pos.index_put((particles,), graph.pos[particles] + walk[:, -1] * dt)
    leaf_to_root = graph.edge_index[:, graph.relation_type == RelationType.LEAF_TO_ROOT]
    if leaf_to_root.shape[1]:  # roots sit at their (now noisy) particles' mean
        leaf, root = leaf_to_root
        for key in ("pos", "vel"):
            values = graph[key]
            means = scatter(values[leaf], root, 0, reduce="mean", dim_size=graph.num_nodes)
            roots = graph.node_type == NodeType.ROOT
            graph[key] = values.index_put((roots,), means[roots])
    return graph


def add_position_noise(graph: ParticleGraph, std: float) -> ParticleGraph:
    """Gaussian noise (std `std`, metres) on the particles' positions at t alone, velocities kept; targets
    stay the true t + 1, so the model learns to pull a misplaced particle back (roots follow their
    particles' mean)."""
    particles = graph.node_type == NodeType.PARTICLE
    noise = torch.randn_like(graph.pos[particles]) * std
    graph.pos = graph.pos.index_put((particles,), graph.pos[particles] + noise)
    leaf_to_root = graph.edge_index[:, graph.relation_type == RelationType.LEAF_TO_ROOT]
    if leaf_to_root.shape[1]:
        leaf, root = leaf_to_root
        means = scatter(graph.pos[leaf], root, 0, reduce="mean", dim_size=graph.num_nodes)
        roots = graph.node_type == NodeType.ROOT
        graph.pos = graph.pos.index_put((roots,), means[roots])
    return graph


def warmup_scale(step: int, warmup: int) -> float:
    """The share of the rate at optimiser step `step` (from 0) of a linear warm-up over `warmup` steps."""
    return min(1.0, (step + 1) / warmup) if warmup > 0 else 1.0


class DynamicsTask(pl.LightningModule):
    """Trains `model` (a config with `_target_`) on normalised next velocities.

    `env`, `model` and `stats` are plain dicts saved as hyperparameters, so a checkpoint rebuilds
    its model with `DynamicsTask.load_from_checkpoint(path)`. `scene` is the env with the model's
    roots (`Scene.for_model(env, model)`, built from them when not given).

    `pushforward`: the model first takes up to this many steps on its own (no gradient; per sample
    0..k, uniformly, so clean states stay in training) to reach the state at t it is trained on (the
    pushforward trick, Brandstetter et al. 2022): it learns to correct the errors it makes itself, as
    a rollout needs. On one CPU process the train loader takes these steps (in its workers, beside
    training) with the weights of two optimiser steps before; elsewhere (GPU, DDP) the training step
    takes them with the current weights (datamodules/pushforward.py). `pushforward_pull` says what
    a pushed sample is trained towards: the fraction of its drift from the truth taken back in one step
    (`pulled_target`).

    `position_noise` (m) jitters the positions at t alone (`add_position_noise`); `lr_warmup_steps`
    ramps the rate up linearly over the first optimiser steps, under either schedule.
    """

    def __init__(
        self,
        env: dict,
        model: dict,
        stats: dict,
        lr: float = 1e-4,
        lr_factor: float = 0.8,
        lr_patience: int = 3,
        lr_schedule: str = "plateau",
        lr_final: float = 0.01,
        velocity_noise: float = 0.0,
        rollouts_per_validation: int = 1,
        pushforward: int = 0,
        pushforward_pull: float = 1.0,
        position_noise: float = 0.0,
        lr_warmup_steps: int = 0,
        scene: Scene | None = None,
    ):
        super().__init__()
        if lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"task.lr_schedule: expected one of {', '.join(LR_SCHEDULES)}, got {lr_schedule!r}")
        check_pull(pushforward_pull)
        self.save_hyperparameters(ignore=["scene"])
        self.scene = scene if scene is not None else Scene.for_model(env, model)
        self.model = build_model(model, self.scene, stats, velocity_noise)
        self.builder = None  # the datamodule's graph builder (its roots' seed), once there is one (setup)
        self.plateau: torch.optim.lr_scheduler.ReduceLROnPlateau | None = None  # stepped here, not by Lightning
        self._plateau_state: dict | None = None  # a resumed run's, until configure_optimizers
        self._valid_losses: list[tuple[float, int]] = []
        self.loader_pushforward: Pushforward | None = None
        self._constant_velocity_value: float | None = (
            None  # its valid rollout MSE, once computed (_constant_velocity_mse)
        )

    @property
    def simulator(self) -> LearnedSimulator:
        """The model as a learned simulator, made on use (a strategy may wrap or replace `self.model`)."""
        return LearnedSimulator(self.model, self.builder)

    def forward(self, graph: ParticleGraph) -> torch.Tensor:
        return self.model(graph)

    def loss(self, graph: ParticleGraph) -> torch.Tensor:
        return torch.nn.functional.mse_loss(self.model(graph), self.simulator.training_targets(graph))

    def setup(self, stage: str) -> None:
        # before configure_optimizers, which may load the train loader (estimated_stepping_batches)
        datamodule = getattr(self.trainer, "datamodule", None)
        self.builder = getattr(datamodule, "builder", None)  # graphs (and roots) as the datamodule builds them
        if stage != "fit":
            return
        one_cpu_process = self.trainer.strategy.root_device.type == "cpu" and self.trainer.world_size == 1
        self.loader_pushforward = None
        if self.hparams.pushforward > 0 and one_cpu_process and hasattr(datamodule, "push_forward"):
            pushforward, pull = self.hparams.pushforward, self.hparams.pushforward_pull
            self.loader_pushforward = datamodule.push_forward(self.model, pushforward, pull)

    def on_train_start(self) -> None:  # also where a run resumed mid-epoch starts
        self._report_epoch_start()

    def on_train_epoch_start(self) -> None:
        self._report_epoch_start()

    def _report_epoch_start(self) -> None:
        if self.loader_pushforward is not None:
            position = self.trainer.datamodule.resume_position(self.current_epoch)
            self.loader_pushforward.epoch_started(self.model, self.current_epoch, position)

    def on_train_batch_end(self, outputs: Any, batch: ParticleGraph, batch_index: int) -> None:
        if self.loader_pushforward is not None:
            self.loader_pushforward.batch_trained(self.model, batch)

    def on_train_end(self) -> None:
        if self.loader_pushforward is not None:
            self.loader_pushforward.training_ended()

    def on_exception(self, exception: BaseException) -> None:
        self.on_train_end()

    def training_step(self, batch: ParticleGraph, batch_index: int) -> torch.Tensor:
        if self.hparams.pushforward > 0 and self.loader_pushforward is None:
            steps = torch.randint(0, self.hparams.pushforward + 1, (batch.num_graphs,)).tolist()
            samples = list(zip(batch.rollout.tolist(), batch.frame.tolist()))
            dataset = self.trainer.datamodule.datasets["train"]
            pull = self.hparams.pushforward_pull
            batch = pushed_forward(self.simulator, dataset, samples, steps, pull).to(self.device)
        if self.hparams.velocity_noise > 0:
            batch = add_input_noise(batch, self.hparams.velocity_noise, self.scene.dt)
        if self.hparams.position_noise > 0:
            batch = add_position_noise(batch, self.hparams.position_noise)
        loss = self.loss(batch)
        self.log("train/loss", loss, batch_size=batch.num_graphs, prog_bar=True)
        return loss

    def validation_step(self, batch: ParticleGraph, batch_index: int) -> None:
        loss = self.loss(batch)
        self.log("valid/loss", loss, batch_size=batch.num_graphs, prog_bar=True)
        self._valid_losses.append((loss.detach(), batch.num_graphs))

    def on_validation_epoch_start(self) -> None:
        self._valid_losses = []
        self._validation_rollouts()  # here, where a weight-averaging callback has put its average in

    def _last_validation_of_epoch(self) -> bool:
        """Whether this validation is the training epoch's last (no other comes before the epoch ends)."""
        trainer = self.trainer
        loop = trainer.fit_loop.epoch_loop
        left = trainer.num_training_batches - (loop.batch_idx + 1)
        return loop.batch_progress.is_last_batch or left < trainer.val_check_batch

    def _step_plateau(self) -> None:
        """The plateau schedule's step on the epoch's last validation loss (all processes' mean), taken
        here so that it comes before that validation's checkpoints (Lightning steps it after them: a run
        resumed from one would miss a step)."""
        trainer = self.trainer
        if self.plateau is None or trainer.sanity_checking or trainer.state.fn != "fit" or not self._valid_losses:
            return
        if not self._last_validation_of_epoch():
            return
        weighted = torch.stack([loss.float() * n for loss, n in self._valid_losses]).sum()
        count = weighted.new_tensor(float(sum(n for _, n in self._valid_losses)))
        weighted, count = trainer.strategy.reduce(torch.stack([weighted, count]), reduce_op="sum")
        self.plateau.step(float(weighted / count))

    def on_validation_epoch_end(self) -> None:
        self._step_plateau()

    def _validation_rollouts(self) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        count = self.hparams.rollouts_per_validation
        if datamodule is None or count <= 0 or self.trainer.sanity_checking:
            return
        valid = datamodule.rollouts["valid"]  # the rollouts advanced together: one model call per step
        result = evaluate_split(self.simulator, valid, max_rollouts=count, progress=False, batch=count)
        self.log("valid/rollout_mse", result["rollout_mse"], prog_bar=True)
        self.log("valid/cv_rollout_mse", self._constant_velocity_mse(valid, count))
        self.log("valid/graph_ms_per_step", result["graph_ms_per_step"])
        self.log("valid/model_ms_per_step", result["model_ms_per_step"])

    def _constant_velocity_mse(self, valid, count: int) -> float:
        """Constant velocity's rollout MSE on the same valid rollouts, logged beside the model's: a
        validation above it predicts worse than keeping every velocity. Computed once a run."""
        if self._constant_velocity_value is None:
            floor = LearnedSimulator(ConstantVelocity(self.scene, self.hparams.stats), self.builder)
            self._constant_velocity_value = evaluate_split(
                floor, valid, max_rollouts=count, progress=False, batch=count
            )["rollout_mse"]
        return self._constant_velocity_value

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # Lightning keeps the optimiser, schedule and loops; torch's random state (input noise, pushforward
        # steps: training draws from nothing else) is kept here, so a resumed run draws what the
        # uninterrupted one would.
        checkpoint["torch_random_state"] = torch.get_rng_state()
        if self.plateau is not None:
            checkpoint["plateau_state"] = self.plateau.state_dict()
        if self.loader_pushforward is not None:
            checkpoint["pushforward_weights"] = self.loader_pushforward.snapshots.state_dict()

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if "torch_random_state" in checkpoint:
            torch.set_rng_state(checkpoint["torch_random_state"])
        if self.loader_pushforward is not None and "pushforward_weights" in checkpoint:
            self.loader_pushforward.snapshots.load_state_dict(checkpoint["pushforward_weights"])
        # a checkpoint written while Lightning held the schedule keeps it among its lr_schedulers
        held = [s for s in checkpoint.get("lr_schedulers", ()) if "num_bad_epochs" in s]
        self._plateau_state = checkpoint.get("plateau_state") or (held[0] if held else None)

    def optimizer_step(self, epoch: int, batch_index: int, optimizer, optimizer_closure=None) -> None:
        """The optimiser's step at the warmed-up rate: the schedule's rate times min(1, (step + 1) / W)
        for W = `lr_warmup_steps`, restored after the step so that the schedule sees its own."""
        scale = warmup_scale(self.trainer.global_step, self.hparams.lr_warmup_steps)
        for group in optimizer.param_groups:
            group["lr"] *= scale
        super().optimizer_step(epoch, batch_index, optimizer, optimizer_closure)
        for group in optimizer.param_groups:
            group["lr"] /= scale

    def configure_optimizers(self) -> dict[str, Any]:
        optimizer = torch.optim.Adam(self.parameters(), lr=self.hparams.lr, betas=(0.9, 0.999))
        if self.hparams.lr_schedule == "exponential":
            # lr down to lr * lr_final at the run's last step, a little every step
            steps = max(int(self.trainer.estimated_stepping_batches), 1)
            scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=self.hparams.lr_final ** (1 / steps))
            return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
        self.plateau = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, mode="min", factor=self.hparams.lr_factor, patience=self.hparams.lr_patience
        )
        if self._plateau_state is not None:
            self.plateau.load_state_dict(self._plateau_state)
        return {"optimizer": optimizer}
