"""`python -m dpi.train -m hparams_search=<env>`: an Optuna study over recipe settings whose objective is
each trial's valid rollout error, kept in SQLite, that a stopped search resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
from omegaconf import OmegaConf
from optuna.trial import TrialState

from dpi.search import trials_to_run
from tests.helpers import ROOT

# A tiny budget: the search's structure, not its result, is under test.
TINY = [
    "debug=fast",
    "model.effect=8",
    "trainer.max_steps=-1",
    "task.rollouts_per_validation=0",
    "search_valid_rollouts=2",
    "logger=none",
    "hydra.sweeper.n_trials=4",
    "hydra.launcher.n_jobs=2",  # batches of two on any machine: one finishes before the next starts
    "hydra.sweeper.sampler.n_startup_trials=2",
]


def search(data: Path, root: Path, *extra: str, session: bool = False) -> subprocess.Popen:
    args = ["-m", "hparams_search=ricegrip", *TINY, f"paths.data_dir={data}", f"paths.root_dir={root}", *extra]
    return subprocess.Popen(
        [sys.executable, "-m", "dpi.train", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=session,  # its own process group: stopping it stops its trials too
    )


def study_at(root: Path) -> optuna.Study:
    return optuna.load_study(study_name="ricegrip", storage=f"sqlite:///{root / 'outputs' / 'search' / 'ricegrip.db'}")


def trials(root: Path, state: TrialState) -> list[optuna.trial.FrozenTrial]:
    try:
        return study_at(root).get_trials(states=(state,))
    except Exception:  # the file, its tables or the study are not written yet
        return []


def stop_when(process: subprocess.Popen, ready) -> None:
    deadline = time.monotonic() + 300
    while not ready():
        assert process.poll() is None, process.communicate()[0][-3000:]
        assert time.monotonic() < deadline, "the search never reached the point to stop it"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def test_a_stopped_search_resumes_to_its_size_rerunning_the_trials_cut_short(simulated_data, tmp_path):
    first = search(simulated_data, tmp_path, session=True)
    searched = 5  # the search's parameters less model.effect, fixed above
    stop_when(
        first,
        lambda: (
            trials(tmp_path, TrialState.COMPLETE)
            and trials(tmp_path, TrialState.RUNNING)
            and all(len(t.params) == searched for t in trials(tmp_path, TrialState.RUNNING))
        ),
    )
    cut_short = [t.params for t in trials(tmp_path, TrialState.RUNNING)]
    completed_before = len(trials(tmp_path, TrialState.COMPLETE))
    assert 0 < completed_before < 4

    resumed = search(simulated_data, tmp_path)
    out = resumed.communicate(timeout=600)[0]
    assert resumed.returncode == 0, out[-3000:]
    study = study_at(tmp_path)
    completed = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(completed) == 4  # the study's size, not 4 more
    assert [t.params for t in study.get_trials(states=(TrialState.FAIL,))] == cut_short
    rerun = [t.params for t in completed[completed_before:]]
    assert all(params in rerun for params in cut_short)
    # each objective is the trial's valid rollout MSE, as its run wrote it
    written = [json.loads(p.read_text()) for p in (tmp_path / "outputs" / "multirun").rglob("metrics.json")]
    assert {t.value for t in completed} <= {m["rollout_mse"] for m in written}
    assert all(m["rollouts"] == 2 and "flex/rollout_mse" not in m for m in written)
    best = OmegaConf.load(next((tmp_path / "outputs" / "multirun").rglob("optimization_results.yaml")))
    assert best.best_value == study.best_value and best.best_params == study.best_params


def test_a_search_needs_enough_valid_rollouts(simulated_data, tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "dpi.train", "hparams_search=ricegrip", "debug=fast", "logger=none"]
        + [f"paths.data_dir={simulated_data}", f"paths.root_dir={tmp_path}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 2, out.stderr[-3000:]
    assert out.stderr.strip().splitlines()[-1] == (
        f"error: search_valid_rollouts: the search's objective needs at least 10 valid rollouts; "
        f"{simulated_data / 'ricegrip'} has 2: python -m dpi.generate env=ricegrip "
        f"generate.n_rollouts=64 generate.valid_rollouts=10 paths.data_dir={simulated_data}"
    )


def test_the_study_size_counts_earlier_trials_and_requeues_those_cut_short(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    assert trials_to_run(storage, "ricegrip", 4) == (4, 0)  # no study yet
    study = optuna.create_study(study_name="ricegrip", storage=storage)
    done = study.ask()
    study.tell(done, done.suggest_float("task.lr", 1e-4, 1e-2))
    cut_short = study.ask()  # a stopped search leaves it running
    lr = cut_short.suggest_float("task.lr", 1e-4, 1e-2)
    assert trials_to_run(storage, "ricegrip", 4) == (3, 2)
    assert study.trials[1].state == TrialState.FAIL
    again = study.ask()
    assert again.suggest_float("task.lr", 1e-4, 1e-2) == lr
