"""DivergenceStop: a run whose validations blow up ends there, saying so, with its best checkpoint kept."""

from __future__ import annotations

import math

import lightning.pytorch as pl


class DivergenceStop(pl.Callback):
    """Stop training at a validation whose `monitor` is not finite or above `factor` times the best so
    far, with one line naming the step, the value and the best; best.ckpt (StableCheckpoint) keeps the
    best validation, which this one cannot beat. `diverged_at` holds the step (None while not)."""

    def __init__(self, monitor: str, factor: float = 1000.0):
        self.monitor, self.factor = monitor, float(factor)
        self.best, self.best_step, self.diverged_at = math.inf, None, None

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.sanity_checking or self.monitor not in trainer.callback_metrics:
            return
        value, step = float(trainer.callback_metrics[self.monitor]), trainer.global_step
        healthy = math.isfinite(value) and value <= self.factor * self.best
        if trainer.strategy.reduce_boolean_decision(healthy, all=True):  # every process stops, or none
            if value < self.best:
                self.best, self.best_step = value, step
            return
        self.diverged_at = step
        trainer.should_stop = True
        print(
            f"diverged at step {step}: {self.monitor} {value:.3g}, above {self.factor:g}x the best "
            f"({self.best:.3g} at step {self.best_step}); best.ckpt keeps that validation",
            flush=True,
        )

    def state_dict(self) -> dict:
        return {"best": self.best, "best_step": self.best_step, "diverged_at": self.diverged_at}

    def load_state_dict(self, state_dict: dict) -> None:
        self.best, self.best_step = state_dict["best"], state_dict["best_step"]  # a resumed run goes on
