"""DynamicsTask: one-step training of a dynamics model, with open-loop rollouts at validation."""

from __future__ import annotations

import math
from typing import Any

import lightning.pytorch as pl
import torch
from torch_geometric.utils import scatter

from datamodules.pushforward import Pushforward, pushed_forward
from dpi.errors import ConfigError
from dpi.evaluation import evaluate_split
from dpi.graph.data import NodeType, ParticleGraph, RelationType
from dpi.model.build import build_model
from dpi.model.motion import velocity_targets
from dpi.scene import Scene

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
    takes them with the current weights (datamodules/pushforward.py).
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
        scene: Scene | None = None,
    ):
        super().__init__()
        if lr_schedule not in LR_SCHEDULES:
            raise ConfigError(f"task.lr_schedule: expected one of {', '.join(LR_SCHEDULES)}, got {lr_schedule!r}")
        self.save_hyperparameters(ignore=["scene"])
        self.scene = scene if scene is not None else Scene.for_model(env, model)
        self.model = build_model(model, self.scene, stats, velocity_noise)
        self.loader_pushforward: Pushforward | None = None

    def forward(self, graph: ParticleGraph) -> torch.Tensor:
        return self.model(graph)

    def loss(self, graph: ParticleGraph) -> torch.Tensor:
        target = velocity_targets(graph, self.model.normalizer, self.scene.dt, self.scene.has_plastic)
        return torch.nn.functional.mse_loss(self.model(graph), target)

    def setup(self, stage: str) -> None:
        # before configure_optimizers, which may load the train loader (estimated_stepping_batches)
        if stage != "fit":
            return
        datamodule = getattr(self.trainer, "datamodule", None)
        one_cpu_process = self.trainer.strategy.root_device.type == "cpu" and self.trainer.world_size == 1
        self.loader_pushforward = None
        if self.hparams.pushforward > 0 and one_cpu_process and hasattr(datamodule, "push_forward"):
            self.loader_pushforward = datamodule.push_forward(self.model, self.hparams.pushforward)

    def on_train_start(self) -> None:  # also where a run resumed mid-epoch starts
        self._report_epoch_start()

    def on_train_epoch_start(self) -> None:
        self._report_epoch_start()

    def _report_epoch_start(self) -> None:
        if self.loader_pushforward is not None:
            self.loader_pushforward.epoch_started(self.model, self.current_epoch)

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
            batch = pushed_forward(self.model, dataset, samples, steps).to(self.device)
        if self.hparams.velocity_noise > 0:
            batch = add_input_noise(batch, self.hparams.velocity_noise, self.scene.dt)
        loss = self.loss(batch)
        self.log("train/loss", loss, batch_size=batch.num_graphs, prog_bar=True)
        return loss

    def validation_step(self, batch: ParticleGraph, batch_index: int) -> None:
        self.log("valid/loss", self.loss(batch), batch_size=batch.num_graphs, prog_bar=True)

    def on_validation_epoch_end(self) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        count = self.hparams.rollouts_per_validation
        if datamodule is None or count <= 0 or self.trainer.sanity_checking:
            return
        result = evaluate_split(
            self.model, datamodule.builder, datamodule.rollouts["valid"], max_rollouts=count, progress=False
        )
        self.log("valid/rollout_mse", result["rollout_mse"], prog_bar=True)
        self.log("valid/graph_ms_per_step", result["graph_ms_per_step"])
        self.log("valid/model_ms_per_step", result["model_ms_per_step"])

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # Lightning keeps the optimiser, schedule and loops; torch's random state (input noise, pushforward
        # steps: training draws from nothing else) is kept here, so a resumed run draws what the
        # uninterrupted one would.
        checkpoint["torch_random_state"] = torch.get_rng_state()

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        if "torch_random_state" in checkpoint:
            torch.set_rng_state(checkpoint["torch_random_state"])

    def configure_optimizers(self) -> dict[str, Any]:
        optimizer = torch.optim.Adam(self.parameters(), lr=self.hparams.lr, betas=(0.9, 0.999))
        if self.hparams.lr_schedule == "exponential":
            # lr down to lr * lr_final at the run's last step, a little every step
            steps = max(int(self.trainer.estimated_stepping_batches), 1)
            scheduler = torch.optim.lr_scheduler.ExponentialLR(optimizer, gamma=self.hparams.lr_final ** (1 / steps))
            return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimizer, mode="min", factor=self.hparams.lr_factor, patience=self.hparams.lr_patience
        )
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "monitor": "valid/loss"}}
