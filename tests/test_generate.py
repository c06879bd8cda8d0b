import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from omegaconf import OmegaConf

from dpi.io.rollouts import RolloutFile, RolloutSet, split_paths
from dpi.sim.generation import _simulate_part, generate
from tests.helpers import ENVS, ROOT, compose_config


def run_cli(tmp_path, *overrides):
    out = subprocess.run(
        [sys.executable, "-m", "dpi.generate", f"paths.root_dir={tmp_path}", *overrides],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.parametrize("env", ENVS)
def test_every_env_generates_files_that_validate(env, tmp_path):
    result = run_cli(tmp_path, f"env={env}", "generate.n_rollouts=4", f"paths.data_dir={tmp_path / 'data'}")
    assert result["rollouts"] == result["simulated"] == 4 and result["rollouts_per_second"] > 0
    sizes = []
    for split in ("train", "valid"):
        with RolloutFile(tmp_path / "data" / env / f"{split}.h5") as f:
            f.validate()
            sizes.append(len(f))
            assert f.rollout(0).num_frames == compose_config("train", [f"env={env}"]).env.frames
    assert sizes == [3, 1]
    assert not (tmp_path / "data" / env / ".parts").exists()


def test_the_same_seed_gives_the_same_bytes(tmp_path):
    for name in ("a", "b"):
        run_cli(tmp_path, "env=fluidfall", "generate.n_rollouts=3", f"paths.data_dir={tmp_path / name}", "seed=5")
    for split in ("train", "valid"):
        assert (tmp_path / "a" / "fluidfall" / f"{split}.h5").read_bytes() == (
            tmp_path / "b" / "fluidfall" / f"{split}.h5"
        ).read_bytes()
    run_cli(tmp_path, "env=fluidfall", "generate.n_rollouts=3", f"paths.data_dir={tmp_path / 'c'}", "seed=6")
    assert (tmp_path / "c" / "fluidfall" / "train.h5").read_bytes() != (
        tmp_path / "a" / "fluidfall" / "train.h5"
    ).read_bytes()


def config(tmp_path, *overrides):
    return compose_config("generate", ["env=fluidfall", f"paths.data_dir={tmp_path / 'data'}", *overrides], tmp_path)


def test_an_interrupted_run_keeps_finished_rollouts_and_redoes_the_rest(tmp_path):
    whole = generate(config(tmp_path, "generate.n_rollouts=5"))
    reference = {
        s: [r.positions for r in RolloutFile(tmp_path / "data" / "fluidfall" / f"{s}.h5")] for s in ("train", "valid")
    }
    for split in ("train", "valid"):
        (tmp_path / "data" / "fluidfall" / f"{split}.h5").unlink()
    # an earlier run finished train rollouts 0 and 2, and left a half-written temporary file
    parts = tmp_path / "data" / "fluidfall" / ".parts"
    parts.mkdir()
    resumed_cfg = config(tmp_path, "generate.n_rollouts=5")
    env_yaml = OmegaConf.to_yaml(resumed_cfg.env, resolve=True)
    for index in (0, 2):
        _simulate_part((env_yaml, 0, "train", index, 1.0, "numba", parts / f"train-{index:05d}.h5"))
    (parts / "train-00001.h5.tmp-999").write_bytes(b"half")
    resumed = generate(resumed_cfg)
    assert resumed["simulated"] == whole["simulated"] - 2
    for split in ("train", "valid"):
        got = [r.positions for r in RolloutFile(tmp_path / "data" / "fluidfall" / f"{split}.h5")]
        assert all(np.array_equal(a, b) for a, b in zip(got, reference[split])) and len(got) == len(reference[split])


def test_generation_killed_at_a_random_moment_and_run_again_writes_the_same_bytes(tmp_path):
    args = ["env=fluidfall", "generate.n_rollouts=8", "generate.workers=2", "seed=3"]
    run_cli(tmp_path, *args, f"paths.data_dir={tmp_path / 'whole'}")
    killed_dir = tmp_path / "killed"
    parts = killed_dir / "fluidfall" / ".parts"
    process = subprocess.Popen(
        [sys.executable, "-m", "dpi.generate", f"paths.root_dir={tmp_path}", *args, f"paths.data_dir={killed_dir}"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its workers too are killed, as a job's are
    )
    while process.poll() is None and len(list(parts.glob("*.h5"))) < 2:
        time.sleep(0.01)
    time.sleep(np.random.default_rng().uniform(0.0, 0.3))  # somewhere in the rollouts that follow
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    done = len(list(parts.glob("*.h5")))
    assert process.returncode == -signal.SIGKILL and 2 <= done < 8, "the run finished before it was killed"
    rerun = run_cli(tmp_path, *args, f"paths.data_dir={killed_dir}")
    assert rerun["simulated"] == 8 - done  # what was finished is not computed again
    for split in ("train", "valid"):
        whole = (tmp_path / "whole" / "fluidfall" / f"{split}.h5").read_bytes()
        assert (killed_dir / "fluidfall" / f"{split}.h5").read_bytes() == whole


def test_shards_together_are_the_whole_split(tmp_path):
    generate(config(tmp_path, "generate.n_rollouts=7"))
    whole = RolloutSet(split_paths(tmp_path / "data", "fluidfall", "train"))
    for shard in range(3):
        generate(
            config(
                tmp_path / "sharded",
                "generate.n_rollouts=7",
                f"generate.shard={shard}",
                "generate.num_shards=3",
                f"paths.data_dir={tmp_path / 'sharded' / 'data'}",
            )
        )
    sharded = RolloutSet(split_paths(tmp_path / "sharded" / "data", "fluidfall", "train"))
    assert len(sharded) == len(whole) == 6 and len(sharded.paths) == 3
    for i in range(len(whole)):
        np.testing.assert_array_equal(sharded.rollout(i).positions, whole.rollout(i).positions)


def error_line(tmp_path, *overrides) -> str:
    """The last stderr line of a `dpi.generate` run that must fail with exit status 2."""
    result = subprocess.run(
        [sys.executable, "-m", "dpi.generate", *overrides, f"paths.root_dir={tmp_path}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2, result.stderr[-2000:]
    return result.stderr.strip().splitlines()[-1]


def test_bad_settings_fail_with_one_line(tmp_path):
    assert (
        error_line(tmp_path, "env=boxbath", "generate.n_rollouts=1")
        == "error: generate.n_rollouts: expected >= 2 (a train and a valid rollout), got 1"
    )


def test_a_count_of_valid_rollouts_adds_to_the_same_split(tmp_path):
    # rollout k of a split comes from (seed, split, k): more valid rollouts leave the train split as it was
    generate(config(tmp_path, "generate.n_rollouts=4", "generate.valid_fraction=0.25"))
    generate(
        config(
            tmp_path / "more",
            "generate.n_rollouts=6",
            "generate.valid_rollouts=3",
            f"paths.data_dir={tmp_path / 'more' / 'data'}",
        )
    )
    sets = {
        (where, split): RolloutSet(split_paths(where, "fluidfall", split))
        for where in (tmp_path / "data", tmp_path / "more" / "data")
        for split in ("train", "valid")
    }
    few, more = tmp_path / "data", tmp_path / "more" / "data"
    assert [len(sets[(few, s)]) for s in ("train", "valid")] == [3, 1]
    assert [len(sets[(more, s)]) for s in ("train", "valid")] == [3, 3]
    for split, count in (("train", 3), ("valid", 1)):
        for i in range(count):
            np.testing.assert_array_equal(
                sets[(few, split)].rollout(i).positions, sets[(more, split)].rollout(i).positions
            )


def test_a_count_of_valid_rollouts_must_leave_a_train_rollout(tmp_path):
    assert (
        error_line(tmp_path, "generate.n_rollouts=3", "generate.valid_rollouts=3")
        == "error: generate.valid_rollouts: expected 1 .. n_rollouts - 1 (2), got 3"
    )
