"""Milliseconds per forward step, graph building and model apart, against the machine's floor.

The model is an env's `paper_<env>` preset (or its CPU recipe) with extra settings; beside it the same
weights with `impl=reference` (the direct per-relation computation) and `precision=bf16`, timed
alternately on the same graphs. The floor is the step's matrix products (`dpi.model.flops`), each
timed alone in float32 at its shape and thread count by the faster of `torch.mm` and oneDNN's linear;
`reference / floor` is the most any float32 path doing the fast path's products could gain.
"""

from __future__ import annotations

import time
from functools import partial

import numpy as np
import torch
from omegaconf import OmegaConf
from torch.utils.flop_counter import FlopCounterMode

from dpi.bench.markdown import table
from dpi.configs import compose_config
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.model import fused
from dpi.model.build import build_model
from dpi.model.flops import MatrixProduct, step_products
from dpi.scene import Scene
from dpi.simulator import LearnedSimulator, StructureBatch
from dpi.state import read_states


def timed(device: torch.device, work) -> float:
    """Seconds `work()` takes, waiting for the device to finish."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    started = time.perf_counter()
    work()
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter() - started


def product_ms(product: MatrixProduct, device: torch.device, repeats: int = 7) -> float:
    """Median milliseconds of one float32 product of this shape, alone, by the faster of torch's own
    product and (on a CPU) oneDNN's linear, which the fast path calls: the floor is the machine's best."""
    a = torch.randn(product.rows, product.fan_in, device=device)
    b = torch.randn(product.fan_in, product.fan_out, device=device)
    ways = [lambda: torch.mm(a, b)]
    if device.type == "cpu" and fused.has_onednn():
        weight = b.t().contiguous()
        ways.append(lambda: fused.onednn_linear(a, weight))
    best = []
    for way in ways:  # the first call of each is left out: oneDNN compiles a product per shape
        times = [timed(device, way) for _ in range(repeats + 1)]
        best.append(float(np.median(times[1:])))
    return 1000 * min(best)


def floor_ms(products: list[MatrixProduct], device: torch.device) -> float:
    """Milliseconds of a step's products, each shape timed once and counted as often as it occurs."""
    shapes: dict[tuple, int] = {}
    for p in products:
        shapes[(p.rows, p.fan_in, p.fan_out)] = shapes.get((p.rows, p.fan_in, p.fan_out), 0) + p.count
    return sum(count * product_ms(MatrixProduct(*shape), device) for shape, count in shapes.items())


def models_of(env: str, data: str, preset: str, model_args: dict, device: str) -> dict[str, torch.nn.Module]:
    """The fast model and the same weights as `reference` and `bf16`, on `device`."""
    overrides = [f"env={env}"] + ([f"experiment=paper_{env}"] if preset == "paper" else [])
    cfg = compose_config("train", overrides)
    args = {**OmegaConf.to_container(cfg.model, resolve=True), **model_args}
    stats = load_or_compute_stats(RolloutSet(split_paths(data, env, "train")))
    scene = Scene.for_model(OmegaConf.to_container(cfg.env, resolve=True), args)
    torch.manual_seed(0)
    models = {impl: build_model({**args, "impl": impl}, scene, stats).eval() for impl in ("fast", "reference")}
    models["bf16"] = build_model({**args, "precision": "bf16"}, scene, stats).eval()
    for name, model in models.items():
        if name != "fast":
            model.load_state_dict(models["fast"].state_dict())
        model.to(torch.device(device))
    return models


def measure(env: str, data: str, preset: str, model_args: dict, steps: int, backend: str, device: str) -> dict:
    """One env's step times on `steps` frames spread over its valid rollouts."""
    models = models_of(env, data, preset, model_args, device)
    simulator = LearnedSimulator(models["fast"], neighbor_backend=backend)
    scene, device = simulator.scene, torch.device(device)
    valid = RolloutSet(split_paths(data, env, "valid"))
    rollouts = [valid.rollout(r) for r in range(len(valid))]
    statics = [(StructureBatch.of([simulator.structure(r)]), simulator.physical_params(r.attrs)) for r in rollouts]
    frames = [(r, t) for r, rollout in enumerate(rollouts) for t in range(scene.history, rollout.num_frames - 1)]
    picks = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, steps).astype(int)]
    states = {(r, t): read_states(rollouts[r], t, scene.history, scene.dt, scene.has_plastic)[0] for r, t in picks}
    graph_s, relations, floors, flops, reference_flops = [], [], [], [], []
    model_s: dict[str, list[float]] = {impl: [] for impl in models}

    def graph_at(r: int, t: int):
        """The graph of frame t of rollout r, built on the CPU and moved to the device (timed)."""
        structure, params = statics[r]
        return simulator.graph(structure, [states[(r, t)]], params).to(device)

    with torch.no_grad():
        for model in models.values():
            model(graph_at(*picks[0]))  # warm-up
        for r, t in picks:
            started = time.perf_counter()
            graph = graph_at(r, t)  # built on the CPU, then moved
            graph_s.append(time.perf_counter() - started)
            relations.append(graph.edge_index.shape[1])
            products = step_products(models["fast"], graph)
            flops.append(sum(p.flops for p in products))
            with FlopCounterMode(display=False) as counter:  # the reference runs plain torch products only
                models["reference"](graph)
            reference_flops.append(counter.get_total_flops())
            floors.append(floor_ms(products, device))
            for impl, model in models.items():
                model_s[impl].append(timed(device, partial(model, graph)))
    fast, reference, bf16 = (1000 * float(np.median(model_s[impl])) for impl in ("fast", "reference", "bf16"))
    return {
        "env": env,
        "particles": int((graph.node_type == 0).sum()),
        "relations": int(np.mean(relations)),
        "backend": backend,
        "graph_ms": 1000 * float(np.median(graph_s)),
        "model_ms": fast,
        "reference_ms": reference,
        "bf16_ms": bf16,
        "gflop": float(np.median(flops)) / 1e9,
        "reference_gflop": float(np.median(reference_flops)) / 1e9,
        "floor_ms": float(np.median(floors)),
        "threads": torch.get_num_threads(),
    }


HEADER = [
    "env",
    "particles",
    "relations",
    "graph ms",
    "fast ms",
    "reference ms",
    "reference / fast",
    "bf16 ms",
    "GFLOP",
    "reference GFLOP",
    "floor ms",
    "fast / floor",
    "reference / floor",
    "threads",
]


def row(r: dict) -> list[str]:
    return [
        r["env"],
        str(r["particles"]),
        str(r["relations"]),
        f"{r['graph_ms']:.1f}",
        f"{r['model_ms']:.1f}",
        f"{r['reference_ms']:.1f}",
        f"{r['reference_ms'] / r['model_ms']:.2f}x",
        f"{r['bf16_ms']:.1f}",
        f"{r['gflop']:.2f}",
        f"{r['reference_gflop']:.2f}",
        f"{r['floor_ms']:.1f}",
        f"{r['model_ms'] / r['floor_ms']:.2f}x",
        f"{r['reference_ms'] / r['floor_ms']:.2f}x",
        str(r["threads"]),
    ]


def step_table(results: list[dict]) -> list[str]:
    return table(HEADER, [row(r) for r in results])
