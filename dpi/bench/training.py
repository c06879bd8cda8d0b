"""Training throughput of the CPU recipes: steps and samples per second per batch size and loader
workers, and where a step's time goes (loading: waiting for the train loader's batch, which builds
the graphs and takes the pushforward steps, in its workers where there are any; forward and loss;
backward; optimiser).

Each env's typed recipe (`python -m dpi.train env=<env>`: its model, noise, pushforward) on its
rollout files, the datamodule's own train loader as training uses it (weights published after each
step, datamodules/pushforward.py), optimiser steps after two of warm-up, timed phase by phase.
"""

from __future__ import annotations

import time

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

from dpi.bench.markdown import table
from dpi.configs import compose_config
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.scene import Scene
from tasks.dynamics import add_input_noise

PHASES = ("loading", "forward", "backward", "optimiser")


def measure(env: str, data: str, batch: int, workers: int, steps: int) -> dict:
    """Steps and samples per second of an env's typed recipe, and each phase's share of a step (%)."""
    overrides = [f"env={env}", f"paths.data_dir={data}", f"datamodule.batch_size={batch}"]
    cfg = compose_config("train", [*overrides, f"datamodule.num_workers={workers}"])
    env_cfg, model_cfg = OmegaConf.to_container(cfg.env, resolve=True), OmegaConf.to_container(cfg.model, resolve=True)
    scene = Scene.for_model(env_cfg, model_cfg)
    torch.manual_seed(0)
    stats = load_or_compute_stats(RolloutSet(split_paths(data, env, "train")))
    task = instantiate(cfg.task)(env=env_cfg, model=model_cfg, stats=stats, scene=scene)
    datamodule = instantiate(cfg.datamodule, _partial_=True)(scene=scene, graph_settings=task.model.graph_settings)
    datamodule.setup("fit")
    optimiser = torch.optim.Adam(task.parameters(), lr=float(cfg.task.lr))
    hparams = task.hparams
    pushforward = None
    if hparams.pushforward > 0:
        pushforward = datamodule.push_forward(task.model, hparams.pushforward, hparams.pushforward_pull)
        pushforward.epoch_started(task.model, 0)
    seconds = dict.fromkeys(PHASES, 0.0)
    loader = iter(datamodule.train_dataloader())
    for step in range(steps + 2):
        if step == 2:
            seconds = dict.fromkeys(PHASES, 0.0)
        started = time.perf_counter()
        graph = next(loader)
        if hparams.velocity_noise > 0:
            graph = add_input_noise(graph, hparams.velocity_noise, scene.dt)
        marks = [time.perf_counter()]
        loss = task.loss(graph)
        marks.append(time.perf_counter())
        optimiser.zero_grad()
        loss.backward()
        marks.append(time.perf_counter())
        optimiser.step()
        if pushforward is not None:  # as DynamicsTask.on_train_batch_end
            pushforward.batch_trained(task.model, graph)
        marks.append(time.perf_counter())
        for phase, begin, end in zip(PHASES, [started, *marks], marks):
            seconds[phase] += end - begin
    total = sum(seconds.values())
    result = {
        "env": env,
        "batch": batch,
        "workers": int(cfg.datamodule.num_workers),
        "steps_per_s": steps / total,
        "samples_per_s": steps * batch / total,
        **{phase: 100 * s / total for phase, s in seconds.items()},
    }
    if pushforward is not None:
        pushforward.training_ended()
    return result


def row(r: dict) -> list[str]:
    shares = [f"{r[p]:.0f}" for p in PHASES]
    return [
        r["env"],
        str(r["batch"]),
        str(r["workers"]),
        f"{r['steps_per_s']:.2f}",
        f"{r['samples_per_s']:.1f}",
        *shares,
    ]


def throughput_table(results: list[dict]) -> list[str]:
    return table(
        ["env", "batch", "workers", "steps/s", "samples/s", *(f"{p} %" for p in PHASES)], [row(r) for r in results]
    )
