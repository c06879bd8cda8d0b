"""StableCheckpoint: the best validation whose neighbours did not diverge, as best.ckpt."""

from __future__ import annotations

import math
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import lightning.pytorch as pl


class StableCheckpoint(pl.Callback):
    """Keep as `<dirpath>/best.ckpt` the state of the validation with the lowest `monitor` among the
    stable ones: those whose neighbouring validations (the one before and the one after) are finite
    and within a factor `divergence` of its value, either way.

    The default factor is infinite: only a neighbour that is not finite rules a validation out, and
    otherwise this is the plain best. Over two seeds of every CPU recipe (docs/hard_cases.md) no
    measured pick was better for a finite factor, and two were worse: at 10 BoxBath seed 1 kept its
    last validation (0.415) over its first (0.031, beside a worse 0.373); at 100 FluidShake seed 0
    would keep 0.214 over 0.0105 (beside a diverging 13.6), which was 3.5x better on six valid
    rollouts and 2.6x on FleX's. Each validation's state waits in `pending.ckpt` until the next
    validation judges it; the last one is judged on the one before it alone. Until a stable
    validation exists, the plain best is kept (`stable_found` says which).
    """

    def __init__(self, dirpath: str, monitor: str, divergence: float = math.inf, filename: str = "best"):
        self.dirpath = Path(dirpath)
        self.monitor, self.divergence, self.filename = monitor, float(divergence), filename
        self.values: list[float] = []  # every validation's monitor value, in order
        self.best_score = math.inf
        self.best_model_path = ""
        self.stable_found = False

    @property
    def pending_path(self) -> Path:
        return self.dirpath / "pending.ckpt"

    def _judge_pending(self, index: int) -> None:
        """Promote the pending state (validation `index`) to best if the rule keeps it now."""
        kept = kept_validation(self.values, self.divergence, judged=index + 1)
        if kept != index or not self.pending_path.is_file():
            return
        self.best_score, self.stable_found = self.values[index], stable(self.values, index, self.divergence)
        best = self.dirpath / f"{self.filename}.ckpt"
        shutil.copyfile(self.pending_path, best)
        self.best_model_path = str(best)

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if trainer.sanity_checking or self.monitor not in trainer.callback_metrics:
            return
        self.values.append(float(trainer.callback_metrics[self.monitor]))
        if len(self.values) > 1:
            self._judge_pending(len(self.values) - 2)
        self.dirpath.mkdir(parents=True, exist_ok=True)
        trainer.save_checkpoint(self.pending_path)

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        if self.values:
            self._judge_pending(len(self.values) - 1)

    def state_dict(self) -> dict[str, Any]:
        keys = ("values", "best_score", "best_model_path", "stable_found")
        return {key: getattr(self, key) for key in keys}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.values = list(state_dict["values"])
        self.best_score = float(state_dict["best_score"])
        self.best_model_path = state_dict["best_model_path"]
        self.stable_found = bool(state_dict["stable_found"])


def stable(values: Sequence[float], index: int, divergence: float) -> bool:
    """Whether validation `index` is finite and its neighbours (the one before and the one after, where
    they exist) are finite and within a factor `divergence` of its value, either way."""
    value = values[index]
    neighbours = list(values[max(index - 1, 0) : index]) + list(values[index + 1 : index + 2])
    return math.isfinite(value) and all(
        math.isfinite(n) and value / divergence <= n <= value * divergence for n in neighbours
    )


def kept_validation(values: Sequence[float], divergence: float, judged: int | None = None) -> int | None:
    """The validation StableCheckpoint keeps among the first `judged` (all by default): the lowest stable
    one, else the lowest finite one; None where none is finite. Stability reads every value given."""
    finite = [i for i in range(len(values) if judged is None else judged) if math.isfinite(values[i])]
    steady = [i for i in finite if stable(values, i, divergence)]
    return min(steady or finite, key=lambda i: (values[i], i)) if finite else None
