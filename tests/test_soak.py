"""A soak run: thousands of training steps with validations, and the process's memory does not grow."""

from __future__ import annotations

from pathlib import Path

import lightning.pytorch as pl
import pytest

from dpi.train import train
from tests.helpers import compose_config


def resident_mib() -> float:
    """The process's resident set size (Linux /proc), MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


class MemoryTrace(pl.Callback):
    def __init__(self, every: int = 250):
        self.every, self.trace = every, []

    def on_train_batch_end(self, trainer, *args) -> None:
        if trainer.global_step % self.every == 0:
            self.trace.append((trainer.global_step, resident_mib()))


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads /proc")
def test_several_thousand_steps_do_not_grow_memory(simulated_data, tmp_path, monkeypatch):
    trace = MemoryTrace()
    monkeypatch.setattr("dpi.train._children", _with(trace))
    overrides = [
        "env=fluidfall",
        "task.velocity_noise=0.01",  # noise, pushforward and validation rollouts all run
        "task.pushforward=2",
        "model.particle_hidden=16",
        "model.relation_hidden=16",
        "model.effect=16",
        f"paths.data_dir={simulated_data}",
        "trainer.max_steps=3000",
        "trainer.limit_val_batches=2",
        "trainer.val_check_interval=1.0",  # a validation with a rollout every epoch (60 steps)
        "flex_eval=false",
        "eval_rollouts=1",
    ]
    train(compose_config("train", overrides, tmp_path))
    steps, rss = zip(*trace.trace)
    print("steps, RSS (MiB):", list(zip(steps, [round(r) for r in rss])))
    settled = rss[len(rss) // 4]  # after the first validations and caches
    assert steps[-1] >= 2750 and max(rss[len(rss) // 4 :]) - settled < 50


def _with(extra: pl.Callback):
    """`dpi.train._children` that also returns `extra` for the callbacks group."""
    from dpi import train as module

    original = module._children

    def children(group):
        made = original(group)
        if group is not None and "model_checkpoint" in group:
            made.append(extra)
        return made

    return children
