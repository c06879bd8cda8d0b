"""StableCheckpoint keeps the best validation whose neighbours did not diverge."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import torch

from tasks.selection import StableCheckpoint, kept_validation


class FakeTrainer:
    """What the callback reads of a trainer: the monitored metric, and a checkpoint that records which
    validation it was saved at."""

    def __init__(self):
        self.sanity_checking, self.callback_metrics, self.validation = False, {}, -1

    def save_checkpoint(self, path):
        path.write_text(str(self.validation))


def picked(values, tmp_path, divergence=10.0) -> tuple[int | None, bool]:
    callback, trainer = StableCheckpoint(str(tmp_path), "valid/rollout_mse", divergence), FakeTrainer()
    for index, value in enumerate(values):
        trainer.validation, trainer.callback_metrics = index, {"valid/rollout_mse": torch.tensor(value)}
        callback.on_validation_end(trainer, SimpleNamespace())
    callback.on_train_end(trainer, SimpleNamespace())
    best = tmp_path / "best.ckpt"
    return (int(best.read_text()) if best.is_file() else None), callback.stable_found


def test_smooth_validations_pick_the_plain_best(tmp_path):
    assert picked([0.9, 0.5, 0.3, 0.35, 0.4], tmp_path) == (2, True)


def test_a_lucky_validation_beside_a_diverged_one_is_passed_over(tmp_path):
    # validations 1 and 3 sit beside a diverged one; 4 is the best of the stable 0 and 4
    assert picked([0.2, 0.05, 1e6, 0.12, 0.1], tmp_path) == (4, True)
    assert picked([0.2, 0.05, float("nan"), 0.12, 0.13], tmp_path) == (4, True)


def test_the_last_validation_is_judged_on_the_one_before(tmp_path):
    # 0.01 is 40x below its only neighbour, which is then unstable too: the first is kept
    assert picked([0.5, 0.4, 0.01], tmp_path) == (0, True)


def test_by_default_only_a_neighbour_that_is_not_finite_rules_a_validation_out(tmp_path):
    # the measured histories: BoxBath seed 1 (a factor of 10 kept 0.415) and FluidShake seed 0 (a factor
    # of 100 kept 0.214); the default keeps their best
    assert picked([0.031, 0.373, 0.415], tmp_path / "bb", math.inf) == (0, True)
    assert picked([0.214, 0.0105, 13.6, 9.14e9, 0.583], tmp_path / "fs", math.inf) == (1, True)
    assert picked([0.2, 0.05, float("nan"), 0.12, 0.13], tmp_path / "nan", math.inf) == (4, True)
    assert StableCheckpoint(str(tmp_path), "m").divergence == math.inf


def test_without_a_stable_validation_the_plain_best_is_kept_and_flagged(tmp_path):
    # FluidShake's CPU run: the first validation, then divergence
    assert picked([0.0457, 1.34e6, 2.41e21, 3.46e18, 4.59e6], tmp_path) == (0, False)


def test_the_rule_on_a_whole_history_is_what_the_callback_kept(tmp_path):
    # benchmarks judge finished runs with kept_validation; it must be the callback's choice, diverged
    # and non-finite values included
    rng = np.random.default_rng(0)
    for trial in range(200):
        values = list(10.0 ** rng.uniform(-3, 3, size=int(rng.integers(1, 9))))
        if trial % 3 == 0:
            values[int(rng.integers(len(values)))] = float("nan")
        directory = tmp_path / str(trial)
        kept, stable_found = picked(values, directory)
        assert kept == kept_validation(values, 10.0), values


def test_its_state_survives_a_resume(tmp_path):
    callback = StableCheckpoint(str(tmp_path), "m")
    callback.values, callback.best_score, callback.best_model_path, callback.stable_found = [1.0, 0.5], 0.5, "x", True
    restored = StableCheckpoint(str(tmp_path), "m")
    restored.load_state_dict(callback.state_dict())
    assert restored.state_dict() == callback.state_dict()
