"""Training resumes from a checkpoint: after SIGKILL from the last epoch's checkpoint as if never
stopped; after SIGTERM from the checkpoint saved at that step."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from tests.helpers import ROOT, Hold

# RiceGrip's recipe draws input noise and pushforward steps, so the random state matters too.
RUN = [
    "env=ricegrip",
    "debug=fast",
    "model.particle_hidden=16",
    "model.relation_hidden=16",
    "model.effect=16",
    "trainer.max_epochs=3",
    "trainer.max_steps=-1",  # stop on epochs: a step limit resumes to the same step, not the same state
    "trainer.limit_train_batches=12",
    "trainer.limit_val_batches=1",
    "trainer.val_check_interval=1.0",  # a checkpoint at each epoch's end
    "task.rollouts_per_validation=0",
    "select_on=valid/loss",
    "eval_rollouts=1",
    "flex_eval=false",
    "logger=none",
]


def start(data: Path, run_dir: Path, *extra: str) -> subprocess.Popen:
    args = [*RUN, f"paths.data_dir={data}", f"paths.root_dir={run_dir}", f"hydra.run.dir={run_dir}", *extra]
    return subprocess.Popen(
        [sys.executable, "-m", "dpi.train", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finished(process: subprocess.Popen) -> str:
    out = process.communicate(timeout=600)[0]
    assert process.returncode == 0, out[-3000:]
    return out


def wait_for_checkpoint(path: Path, process: subprocess.Popen) -> dict:
    """The checkpoint at `path` once it is complete, while `process` still runs."""
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        assert process.poll() is None, "the run ended before it could be stopped"
        try:
            return torch.load(path, map_location="cpu", weights_only=False)
        except (FileNotFoundError, RuntimeError, EOFError):
            time.sleep(0.05)
    raise AssertionError(f"no checkpoint at {path}")


def wait_for_file(path: Path, process: subprocess.Popen) -> None:
    deadline = time.monotonic() + 300
    while not path.exists():
        assert process.poll() is None and time.monotonic() < deadline, f"{path} never written"
        time.sleep(0.05)


def load(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=False)


def assert_same_training_state(resumed: dict, uninterrupted: dict) -> None:
    assert resumed["global_step"] == uninterrupted["global_step"]
    assert resumed["epoch"] == uninterrupted["epoch"]
    (mine,), (theirs,) = resumed["optimizer_states"], uninterrupted["optimizer_states"]
    assert mine["state"].keys() == theirs["state"].keys()
    for key, moments in theirs["state"].items():
        for name, value in moments.items():  # step, exp_avg, exp_avg_sq
            torch.testing.assert_close(mine["state"][key][name], value, rtol=0, atol=0)
    # the plateau schedule is stepped before an epoch's checkpoints are written: its state is exact too
    assert resumed["plateau_state"] == uninterrupted["plateau_state"]
    assert uninterrupted["plateau_state"]["last_epoch"] >= 1  # a step per finished epoch
    for name, weight in uninterrupted["state_dict"].items():
        torch.testing.assert_close(resumed["state_dict"][name], weight, rtol=0, atol=0)


@pytest.fixture(scope="module")
def uninterrupted(simulated_data, tmp_path_factory) -> dict:
    run_dir = tmp_path_factory.mktemp("uninterrupted")
    finished(start(simulated_data, run_dir))
    return load(run_dir / "checkpoints" / "last.ckpt")


def test_a_run_killed_and_resumed_from_last_ckpt_ends_as_one_never_killed(uninterrupted, simulated_data, tmp_path):
    killed = start(simulated_data, tmp_path / "killed")
    first = wait_for_checkpoint(tmp_path / "killed" / "checkpoints" / "last.ckpt", killed)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert killed.returncode == -signal.SIGKILL and first["global_step"] < uninterrupted["global_step"]
    kept = tmp_path / "kept.ckpt"  # the resumed run writes its own last.ckpt over the killed one's
    kept.write_bytes((tmp_path / "killed" / "checkpoints" / "last.ckpt").read_bytes())
    assert load(kept)["global_step"] < uninterrupted["global_step"]
    finished(start(simulated_data, tmp_path / "resumed", f"ckpt_path={kept}"))
    assert_same_training_state(load(tmp_path / "resumed" / "checkpoints" / "last.ckpt"), uninterrupted)


def test_sigterm_saves_the_step_it_stopped_at_and_the_run_resumes_from_it(uninterrupted, simulated_data, tmp_path):
    stopped = start(simulated_data, tmp_path / "stopped")
    wait_for_checkpoint(tmp_path / "stopped" / "checkpoints" / "last.ckpt", stopped)
    stopped.send_signal(signal.SIGTERM)
    out = stopped.communicate(timeout=300)[0]
    assert stopped.returncode == 128 + signal.SIGTERM, out[-3000:]
    saved = tmp_path / "stopped" / "checkpoints" / "interrupted.ckpt"
    step = load(saved)["global_step"]
    assert f"stopped by SIGTERM at step {step}; resume with ckpt_path={saved}" in out
    assert 0 < step < uninterrupted["global_step"]
    finished(start(simulated_data, tmp_path / "resumed", f"ckpt_path={saved}"))
    assert load(tmp_path / "resumed" / "checkpoints" / "last.ckpt")["global_step"] == uninterrupted["global_step"]


# As a recipe runs: it stops on max_steps, validates (and writes last.ckpt) twice an epoch of 12 batches, at
# steps 6, 12, 18 and 24, and its loader worker pushes forward with weights published before the checkpoint.
MID_EPOCH = [
    "trainer.max_steps=24",
    "trainer.max_epochs=10",
    "trainer.val_check_interval=0.5",
    "task.rollouts_per_validation=1",
    "datamodule.num_workers=1",
]


@pytest.fixture(scope="module")
def uninterrupted_by_steps(simulated_data, tmp_path_factory) -> dict:
    run_dir = tmp_path_factory.mktemp("uninterrupted_by_steps")
    finished(start(simulated_data, run_dir, *MID_EPOCH))
    return load(run_dir / "checkpoints" / "last.ckpt")


# where the run is killed: (Hold's arguments, last.ckpt's step, its epoch and batches of that epoch trained)
KILLS = {
    "just_after_a_mid_epoch_checkpoint": ("step=18", 18, 1, 6),
    "during_a_validation": ("validation=2", 6, 0, 6),
    "just_after_an_epoch_end": ("step=12", 12, 0, 12),
}


@pytest.mark.parametrize("when", KILLS)
def test_a_run_killed_with_sigkill_resumes_to_the_same_weights(when, uninterrupted_by_steps, simulated_data, tmp_path):
    where, step, epoch, trained = KILLS[when]
    held = tmp_path / "held"
    hold = [
        f"+callbacks.hold._target_={Hold.__module__}.Hold",
        f"+callbacks.hold.marker={held}",
        f"+callbacks.hold.{where}",
    ]
    killed = start(simulated_data, tmp_path / "killed", *MID_EPOCH, *hold)
    wait_for_file(held, killed)
    killed.send_signal(signal.SIGKILL)
    killed.wait()
    assert killed.returncode == -signal.SIGKILL
    kept = tmp_path / "kept.ckpt"
    kept.write_bytes((tmp_path / "killed" / "checkpoints" / "last.ckpt").read_bytes())
    state = load(kept)
    assert state["global_step"] == step
    assert state["RolloutDataModule"] == {"epoch": epoch, "batches_trained": trained}
    finished(start(simulated_data, tmp_path / "resumed", *MID_EPOCH, f"ckpt_path={kept}"))
    assert_same_training_state(load(tmp_path / "resumed" / "checkpoints" / "last.ckpt"), uninterrupted_by_steps)


def test_a_missing_checkpoint_is_one_clear_error(simulated_data, tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "dpi.train",
            *RUN,
            f"paths.data_dir={simulated_data}",
            f"paths.root_dir={tmp_path}",
            f"ckpt_path={tmp_path / 'nothing.ckpt'}",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1] == f"error: ckpt_path: no checkpoint file at {tmp_path / 'nothing.ckpt'}"


def test_a_run_whose_loader_worker_pushes_forward_trains_as_one_without(uninterrupted, simulated_data, tmp_path):
    # the worker steps with the weights that trained the batch before, as the training process would
    finished(start(simulated_data, tmp_path / "worker", "datamodule.num_workers=1"))
    assert_same_training_state(load(tmp_path / "worker" / "checkpoints" / "last.ckpt"), uninterrupted)
