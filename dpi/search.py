"""Resuming the Optuna study of `hparams_search=<env>` (hydra-optuna-sweeper behind it).

hydra-optuna-sweeper starts `n_trials` new trials each time it runs. `ResumeStudy`, a Hydra callback
that runs before the sweeper is made, turns `n_trials` into the size of the study in its storage: a
search that was stopped part way and is started again with the same command first re-runs the trials
the stop cut short (the same parameters, enqueued) and then only as many new trials as the study lacks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import optuna
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, read_write
from optuna.trial import TrialState

SQLITE = "sqlite:///"


class ResumeStudy(Callback):
    """hydra.callbacks entry: `hydra.sweeper.n_trials` counts the study's completed trials too."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweeper = config.hydra.sweeper
        if sweeper.get("storage") is None:
            return
        make_parent_folder(str(sweeper.storage))
        lacking, earlier = trials_to_run(str(sweeper.storage), sweeper.study_name, int(sweeper.n_trials))
        with read_write(sweeper):
            sweeper.n_trials = lacking
            if sweeper.sampler.get("seed") is not None:  # else its random start-up trials repeat the earlier ones
                sweeper.sampler.seed = int(sweeper.sampler.seed) + earlier


def make_parent_folder(storage: str) -> None:
    """SQLite creates its file, not the folder that holds it."""
    if storage.startswith(SQLITE):
        Path(storage[len(SQLITE) :]).parent.mkdir(parents=True, exist_ok=True)


def trials_to_run(storage: str, study_name: str | None, n_trials: int) -> tuple[int, int]:
    """How many trials the study at `storage` lacks of `n_trials` completed ones, and how many trials
    it holds already.

    Trials left running by a stopped search are marked failed and their parameters enqueued, so that
    the sweeper's next `study.ask()` runs them again: one study takes one search at a time.
    """
    try:
        study = optuna.load_study(study_name=study_name, storage=storage)
    except (KeyError, ValueError):  # no such study yet: a new search
        return n_trials, 0
    held = len(study.trials)
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(trial.number, state=TrialState.FAIL)
        study.enqueue_trial(trial.params)
    completed = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return max(0, n_trials - len(completed)), held
