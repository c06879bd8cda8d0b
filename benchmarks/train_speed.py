"""Training throughput of the CPU recipes: steps and samples per second per batch size and loader
workers, and where a step's time goes (loading: waiting for the train loader's batch, which builds
the graphs and takes the pushforward steps, in its workers where there are any; forward and loss;
backward; optimiser).

    python benchmarks/train_speed.py --data <data dir with the envs' rollout files>
        [--envs ricegrip boxbath] [--batches 1 4 8 16] [--workers 0 1] [--steps 30] [--threads 1]
        [--out docs/results.md]

Each env's typed recipe (`python -m dpi.train env=<env>`: its model, noise, pushforward) on its
rollout files, the datamodule's own train loader as training uses it (weights published after each
step, datamodules/pushforward.py), `--steps` optimiser steps after two of warm-up, timed phase by
phase. With `--out` the table replaces the `train_speed` section of that Markdown file.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from omegaconf import OmegaConf

from dpi.entry import setup_process
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.provenance import provenance, replace_section, shown_command
from dpi.scene import Scene
from tasks.dynamics import add_input_noise

CONF = Path(__file__).resolve().parents[1] / "conf"
PHASES = ("loading", "forward", "backward", "optimiser")


def measure(env: str, data: str, batch: int, workers: int, steps: int) -> dict:
    overrides = [f"env={env}", f"paths.data_dir={data}", f"datamodule.batch_size={batch}"]
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=[*overrides, f"datamodule.num_workers={workers}"])
    env_cfg, model_cfg = OmegaConf.to_container(cfg.env, resolve=True), OmegaConf.to_container(cfg.model, resolve=True)
    scene = Scene.for_model(env_cfg, model_cfg)
    torch.manual_seed(0)
    stats = load_or_compute_stats(RolloutSet(split_paths(data, env, "train")))
    task = instantiate(cfg.task)(env=env_cfg, model=model_cfg, stats=stats, scene=scene)
    datamodule = instantiate(cfg.datamodule, _partial_=True)(scene=scene, graph_settings=task.model.graph_settings)
    datamodule.setup("fit")
    optimiser = torch.optim.Adam(task.parameters(), lr=float(cfg.task.lr))
    hparams = task.hparams
    pushforward = datamodule.push_forward(task.model, hparams.pushforward) if hparams.pushforward > 0 else None
    if pushforward is not None:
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--envs", nargs="+", default=["ricegrip", "boxbath"])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 4, 8, 16])
    parser.add_argument("--workers", type=int, nargs="+", default=[0, 1], help="the train loader's num_workers")
    parser.add_argument("--steps", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, help="a Markdown file whose train_speed section to rewrite")
    args = parser.parse_args()
    setup_process(args.threads)
    lines = [
        "| env | batch | workers | steps/s | samples/s | " + " | ".join(f"{p} %" for p in PHASES) + " |",
        "| --- | ---: | ---: | ---: | ---: | " + " | ".join("---:" for _ in PHASES) + " |",
    ]
    print("\n".join(lines), flush=True)
    for env in args.envs:
        for batch, workers in [(b, w) for b in args.batches for w in args.workers]:
            r = measure(env, args.data, batch, workers, args.steps)
            shares = " | ".join(f"{r[p]:.0f}" for p in PHASES)
            lines.append(
                f"| {env} | {batch} | {r['workers']} | {r['steps_per_s']:.2f} | {r['samples_per_s']:.1f} | {shares} |"
            )
            print(lines[-1], flush=True)
    if args.out:
        command = shown_command("benchmarks/train_speed.py", {"--data": "<data dir>"})
        replace_section(args.out, "train_speed", provenance(command, args.threads) + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    main()
