"""Milliseconds per forward step (graph build and model apart) on rollout files, per env and model,
against the floor of this machine.

    python benchmarks/step_speed.py --data <data dir> [--envs fluidfall boxbath ...] [--threads 1 2]
        [--preset paper|recipe] [--model-args effect=200 ...] [--steps 20] [--out docs/results.md]

The model is the env's `paper_<env>` preset (paper sizes, original features; `--preset recipe`: the
CPU recipe's) with `--model-args` on top; beside it the same weights with `impl=reference` (the direct
per-relation computation) and with `precision=bf16`, timed alternately on the same graphs. The floor
is the step's matrix products (`dpi.model.flops`), each timed alone in float32 at its shape and thread
count, by the faster of `torch.mm` and oneDNN's linear (on a CPU); the reference's operations are
counted by `torch.utils.flop_counter`. *reference / floor*: the most that any float32 path doing the
fast path's products could gain over the reference. Prints a Markdown table per thread count.
"""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torch.utils.flop_counter import FlopCounterMode

from datamodules.rollouts import RolloutSamples
from dpi.entry import setup_process
from dpi.graph.builder import GraphBuilder
from dpi.graph.neighbors import DEFAULT_BACKEND
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.model import fused
from dpi.model.build import build_model
from dpi.model.flops import MatrixProduct, step_products
from dpi.provenance import provenance, replace_section, shown_command
from dpi.scene import Scene

CONF = Path(__file__).resolve().parents[1] / "conf"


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
    if device.type == "cpu" and fused.MKLDNN_LINEAR is not None:
        weight = b.t().contiguous()
        ways.append(lambda: fused.MKLDNN_LINEAR(a, weight, None, "none", [], ""))
    best = []
    for way in ways:  # the first call of each is left out: oneDNN compiles a product per shape
        times = [timed(device, way) for _ in range(repeats + 1)]
        best.append(float(np.median(times[1:])))
    return 1000 * min(best)


def floor_ms(products: list[MatrixProduct], device: torch.device) -> float:
    shapes: dict[tuple, int] = {}
    for p in products:
        shapes[(p.rows, p.fan_in, p.fan_out)] = shapes.get((p.rows, p.fan_in, p.fan_out), 0) + p.count
    return sum(count * product_ms(MatrixProduct(*shape), device) for shape, count in shapes.items())


def measure(env: str, data: str, preset: str, model_args: dict, steps: int, backend: str, device: str) -> dict:
    overrides = [f"env={env}"] + ([f"experiment=paper_{env}"] if preset == "paper" else [])
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=overrides)
    args = {**OmegaConf.to_container(cfg.model, resolve=True), **model_args}
    rollouts = RolloutSet(split_paths(data, env, "valid"))
    stats = load_or_compute_stats(RolloutSet(split_paths(data, env, "train")))
    scene = Scene.for_model(OmegaConf.to_container(cfg.env, resolve=True), args)
    torch.manual_seed(0)
    device = torch.device(device)
    models = {impl: build_model({**args, "impl": impl}, scene, stats).eval() for impl in ("fast", "reference")}
    models["bf16"] = build_model({**args, "precision": "bf16"}, scene, stats).eval()
    for name, model in models.items():
        if name != "fast":
            model.load_state_dict(models["fast"].state_dict())
        model.to(device)
    builder = GraphBuilder(scene, backend, **models["fast"].graph_settings)
    samples = RolloutSamples(rollouts, builder)
    picks = np.linspace(0, len(samples) - 1, steps).astype(int)
    graph_s, relations, floors, flops, reference_flops = [], [], [], [], []
    model_s: dict[str, list[float]] = {impl: [] for impl in models}
    with torch.no_grad():
        for model in models.values():
            model(samples[int(picks[0])].to(device))  # warm-up
        for i in picks:
            started = time.perf_counter()
            graph = samples[int(i)].to(device)  # built on the CPU, then moved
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
    particles = int((graph.node_type == 0).sum())
    fast, reference, bf16 = (1000 * float(np.median(model_s[impl])) for impl in ("fast", "reference", "bf16"))
    return {
        "env": env,
        "particles": particles,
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True)
    parser.add_argument("--envs", nargs="+", default=["fluidfall", "boxbath", "fluidshake", "ricegrip"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--backend", default=DEFAULT_BACKEND)
    parser.add_argument("--device", default="cpu", help="where the models run (cpu, cuda)")
    parser.add_argument("--preset", choices=("paper", "recipe"), default="paper")
    parser.add_argument("--out", type=Path, help="a Markdown file whose step_speed section to rewrite")
    parser.add_argument("--model-args", nargs="*", default=[], help="key=value model settings")
    args = parser.parse_args()
    model_args = {k: yaml.safe_load(v) for k, v in (a.split("=", 1) for a in args.model_args)}
    print(f"model settings: {model_args or 'defaults'}")
    header = [
        "| env | particles | relations | graph ms | fast ms | reference ms | reference / fast | bf16 ms | "
        "GFLOP | reference GFLOP | floor ms | fast / floor | reference / floor | threads |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    lines = list(header)
    print("\n".join(lines), flush=True)
    for threads in args.threads:
        setup_process(threads)
        for env in args.envs:
            r = measure(env, args.data, args.preset, model_args, args.steps, args.backend, args.device)
            lines.append(
                f"| {r['env']} | {r['particles']} | {r['relations']} | {r['graph_ms']:.1f} | {r['model_ms']:.1f} | "
                f"{r['reference_ms']:.1f} | {r['reference_ms'] / r['model_ms']:.2f}x | {r['bf16_ms']:.1f} | "
                f"{r['gflop']:.2f} | {r['reference_gflop']:.2f} | {r['floor_ms']:.1f} | "
                f"{r['model_ms'] / r['floor_ms']:.2f}x | {r['reference_ms'] / r['floor_ms']:.2f}x | {r['threads']} |"
            )
            print(lines[-1], flush=True)
    if args.out:
        command = shown_command("benchmarks/step_speed.py", {"--data": "<imported FleX data>"})
        threads = " and ".join(str(t) for t in args.threads)
        replace_section(args.out, "step_speed", provenance(command, threads) + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    main()
