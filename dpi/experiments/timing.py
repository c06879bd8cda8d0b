"""Step times of many runs' models measured in one process, on the same frames, interleaved.

Times that runs report themselves come from different processes and moments of a shared machine; these
are comparable: every model steps through the same frames of its env, round-robin over `repeats` passes
(a load spike hits every model alike), and each keeps the median pass. Each step starts from the
ground-truth state of its frame, so the graphs, and with them a step's work, do not depend on what the
model predicts: a model built untrained from a run's config times as its checkpoint would, which lets
a later report time the runs of an earlier one again beside new ones.
"""

from __future__ import annotations

import statistics
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from dpi.evaluation import flex_dir, load_rollouts
from dpi.experiments.runs import Run
from dpi.io.rollouts import Rollout, RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.model.build import build_model
from dpi.scene import Scene
from dpi.simulator import LearnedSimulator, StepTimer, StructureBatch
from dpi.state import read_states
from tasks.checkpoints import load_task


def run_env(run: Run) -> dict:
    return OmegaConf.to_container(run.config.env, resolve=True)


def run_model(run: Run, data_dir: Path | None = None) -> torch.nn.Module:
    """The run's selected checkpoint; without one (a model with nothing to train, or a run joined from an
    earlier report.json) a model built from its config, normalised by the training split in `data_dir`
    (default: the run's own data dir)."""
    if run.metrics.get("checkpoint") and run.joined_from is None:
        return load_task(run.metrics["checkpoint"]).model
    env, model = run_env(run), OmegaConf.to_container(run.config.model, resolve=True)
    stats = load_or_compute_stats(RolloutSet(split_paths(data_dir or run.data_dir, env["name"], "train")))
    return build_model(model, Scene.for_model(env, model), stats).eval()


@torch.no_grad()
def time_steps(simulator: LearnedSimulator, rollout: Rollout, where: str) -> StepTimer:
    """One step from the ground-truth state of every frame after the history, timed."""
    scene, timer = simulator.scene, StepTimer()
    structure = StructureBatch.of([simulator.structure(rollout, where)])
    params = simulator.physical_params(rollout.attrs, where)
    for t in range(scene.history, rollout.num_frames - 1):
        state = read_states(rollout, t, scene.history, scene.dt, scene.has_plastic)[0]
        simulator.step(structure, [state], params, timer)
    return timer


def timing_frames(run: Run, reference_dir: str | Path, steps: int) -> tuple[Rollout, str]:
    """The frames an env's models are timed on: its first FleX reference rollout where present, else the
    first valid rollout of the run's data; `steps` steps after the history. Also where they came from.
    `run` is a run dir (not a joined run) of the env."""
    env = run_env(run)
    source = flex_dir(reference_dir, env)
    if (source / "valid").is_dir():
        rollout, where = load_rollouts(env, source, "valid")[0], f"FleX reference rollout 0 of {env['name']}"
    else:
        valid = RolloutSet(split_paths(run.data_dir, env["name"], "valid"))
        rollout, where = valid.rollout(0), "valid rollout 0"
    return rollout.first_frames(int(env["history"]) + 1 + steps), where


def time_runs(runs: list[Run], reference_dir: str | Path, steps: int, repeats: int) -> list[dict]:
    """Per run: ms per step for the graph and the model, relations per step, and the frames used. Every
    env needs a run dir among `runs` (its frames and data); joined runs are timed on their config."""
    frames, data_dirs = {}, {}
    for run in runs:
        if run.env not in frames and run.joined_from is None:
            frames[run.env], data_dirs[run.env] = timing_frames(run, reference_dir, steps), run.data_dir
    models = [run_model(run, data_dirs[run.env]) for run in tqdm(runs, desc="loading models", unit="run")]
    simulators = [LearnedSimulator(m) for m in models]
    passes: list[list[StepTimer]] = [[] for _ in runs]
    for attempt in tqdm(range(repeats + 1), desc="timing passes", unit="pass"):
        for i, (run, simulator) in enumerate(zip(runs, simulators)):
            timer = time_steps(simulator, frames[run.env][0], where=str(run.dir))
            if attempt > 0:  # the first pass warms caches and allocators
                passes[i].append(timer)
    results = []
    for run, timers in zip(runs, passes):
        steps_done = [max(t.steps, 1) for t in timers]
        results.append(
            {
                "graph_ms_per_step": statistics.median(1000 * t.graph_seconds / s for t, s in zip(timers, steps_done)),
                "model_ms_per_step": statistics.median(1000 * t.model_seconds / s for t, s in zip(timers, steps_done)),
                "relations_per_step": timers[0].relations / steps_done[0],
                "timed_on": frames[run.env][1],
                "threads": torch.get_num_threads(),
            }
        )
    return results
