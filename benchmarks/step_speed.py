"""Milliseconds per forward step (graph build and model apart) on rollout files, per env and model.

    python benchmarks/step_speed.py --data <data dir> [--envs fluidfall boxbath ...] [--threads 1]
        [--model-args features=original effect=200 ...] [--steps 20]

Prints a Markdown table: env, particles, relations, neighbour backend, graph ms, model ms, threads.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from datamodules.rollouts import RolloutSamples
from dpi.graph.builder import GraphBuilder
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.model.build import build_model
from dpi.scene import Scene

CONF = Path(__file__).resolve().parents[1] / "conf"


def measure(env: str, data: str, model_args: dict, steps: int, backend: str) -> dict:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=[f"env={env}"])
    args = {**OmegaConf.to_container(cfg.model, resolve=True), **model_args}
    rollouts = RolloutSet(split_paths(data, env, "valid"))
    stats = load_or_compute_stats(RolloutSet(split_paths(data, env, "train")))
    scene = Scene.for_model(OmegaConf.to_container(cfg.env, resolve=True), args)
    model = build_model(args, scene, stats).eval()
    builder = GraphBuilder(model.scene, backend, **model.graph_settings)
    samples = RolloutSamples(rollouts, builder)
    picks = np.linspace(0, len(samples) - 1, steps).astype(int)
    graph_s, model_s, relations = [], [], []
    with torch.no_grad():
        model(samples[int(picks[0])])  # warm-up
        for i in picks:
            started = time.perf_counter()
            graph = samples[int(i)]
            built = time.perf_counter()
            model(graph)
            graph_s.append(built - started)
            model_s.append(time.perf_counter() - built)
            relations.append(graph.edge_index.shape[1])
    particles = int((graph.node_type == 0).sum())
    return {
        "env": env,
        "particles": particles,
        "relations": int(np.mean(relations)),
        "backend": backend,
        "graph_ms": 1000 * float(np.median(graph_s)),
        "model_ms": 1000 * float(np.median(model_s)),
        "threads": torch.get_num_threads(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--envs", nargs="+", default=["fluidfall", "boxbath", "fluidshake", "ricegrip"])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--backend", default="kdtree")
    parser.add_argument("--model-args", nargs="*", default=[], help="key=value model settings")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model_args = {k: yaml.safe_load(v) for k, v in (a.split("=", 1) for a in args.model_args)}
    print(f"model settings: {model_args or 'defaults'}")
    print("| env | particles | relations | backend | graph ms | model ms | threads |")
    print("| --- | ---: | ---: | --- | ---: | ---: | ---: |")
    for env in args.envs:
        r = measure(env, args.data, model_args, args.steps, args.backend)
        print(
            f"| {r['env']} | {r['particles']} | {r['relations']} | {r['backend']} | {r['graph_ms']:.1f} | "
            f"{r['model_ms']:.1f} | {r['threads']} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
