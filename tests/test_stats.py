import json
import os

import numpy as np
import pytest

from dpi.io.rollouts import RolloutSet, write_rollouts
from dpi.io.stats import Moments, load_or_compute_stats, stats_path
from tests.helpers import make_rollout


def test_moments_combine_like_one_pass():
    rng = np.random.default_rng(0)
    parts = [rng.normal(size=(n, 3)) * [1, 2, 3] + [4, 5, 6] for n in (10, 200, 37)]
    moments = Moments.empty()
    for part in parts:
        moments.add(part)
    whole = np.concatenate(parts)
    np.testing.assert_allclose(moments.mean, whole.mean(0))
    np.testing.assert_allclose(moments.std, whole.std(0))
    assert moments.count == len(whole)


def test_stats_come_from_train_only_and_follow_its_changes(tmp_path):
    folder = tmp_path / "boxbath"
    train = [make_rollout(frames=6, seed=s) for s in range(2)]
    write_rollouts(folder / "train.h5", train, env="boxbath", dt=0.5, generator="test")
    write_rollouts(folder / "valid.h5", [make_rollout(seed=9)], env="boxbath", dt=0.5, generator="test")
    stats = load_or_compute_stats(RolloutSet([folder / "train.h5"]))
    positions = np.concatenate([r.positions.reshape(-1, 3) for r in train])
    velocities = np.concatenate([(np.diff(r.positions, axis=0) / 0.5).reshape(-1, 3) for r in train])
    np.testing.assert_allclose(stats["position"]["mean"], positions.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats["velocity"]["std"], velocities.std(0), rtol=1e-5)
    assert stats["position"]["count"] == 2 * 6 * 7
    assert json.loads(stats_path([folder / "train.h5"]).read_text())["stats"] == stats

    # unchanged data: read back, not recomputed
    cached = stats_path([folder / "train.h5"]).stat().st_mtime_ns
    assert load_or_compute_stats(RolloutSet([folder / "train.h5"])) == stats
    assert stats_path([folder / "train.h5"]).stat().st_mtime_ns == cached

    shifted = [make_rollout(frames=6, seed=s) for s in range(2)]
    for r in shifted:
        r.positions += 10
    write_rollouts(folder / "train.h5", shifted, env="boxbath", dt=0.5, generator="test")
    os.utime(folder / "train.h5", ns=(1, 1))  # a different mtime even on coarse clocks
    restats = load_or_compute_stats(RolloutSet([folder / "train.h5"]))
    assert restats["position"]["mean"] == pytest.approx((np.array(stats["position"]["mean"]) + 10).tolist())
