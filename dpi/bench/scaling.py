"""Milliseconds per step and peak memory against particle count: a block of fluid from 1 thousand to
100 thousand particles, graph building and model apart.

The block is a jittered cubic lattice at half the neighbour radius (FluidFall's radius, 0.08 m, so
about 30 neighbours per particle, as in FluidFall's FleX frames), at rest; the model is `paper_fluidfall`
(paper sizes, original features, random weights), one stage of L = 2 steps. Each size is timed
(median of the repeats) after a warm-up step. Peak memory is the process's resident-set high-water
mark after that size (sizes run in increasing order, so each size's own peak); on a GPU, the device
memory allocated at most.
"""

from __future__ import annotations

import resource
import textwrap
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from dpi.bench.markdown import table  # noqa: E402
from dpi.configs import compose_config  # noqa: E402
from dpi.entry import setup_process  # noqa: E402
from dpi.model.build import build_model  # noqa: E402
from dpi.model.flops import step_products  # noqa: E402
from dpi.scene import Scene  # noqa: E402
from dpi.simulator import LearnedSimulator, StructureBatch  # noqa: E402
from dpi.state import FrameState  # noqa: E402


def fluid_block(count: int, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """`count` points of a jittered cubic lattice, filled row by row. Shapes: -> (count, 3)."""
    side = int(np.ceil(count ** (1 / 3)))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:count]
    return (grid + 0.1 * rng.standard_normal(grid.shape)) * spacing + np.array([0.0, spacing, 0.0])


def setup(threads: int, precision: str, device: str) -> tuple[LearnedSimulator, float]:
    """`paper_fluidfall` with random weights on `device`, and the neighbour radius."""
    cfg = compose_config("train", ["env=fluidfall", "experiment=paper_fluidfall"])
    env = OmegaConf.to_container(cfg.env, resolve=True)
    args = {**OmegaConf.to_container(cfg.model, resolve=True), "precision": precision}
    unit = {"mean": [0.0] * 3, "std": [1.0] * 3, "count": 1.0}
    stats = {"position": unit, "velocity": unit}
    scene = Scene.for_model(env, args)
    torch.manual_seed(0)
    setup_process(threads)
    model = build_model(args, scene, stats).eval().to(device)
    return LearnedSimulator(model), env["neighbor_radius"]


def synchronized(device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return time.perf_counter()


def measure(simulator: LearnedSimulator, radius: float, count: int, repeats: int) -> dict:
    """Times of one step of a fluid block of `count` particles, and the peak memory after it."""
    model = simulator.model
    positions = fluid_block(count, radius / 2, np.random.default_rng(count))
    material, instance = np.full(count, int(model.scene.objects[0].material)), np.zeros(count, dtype=np.int64)
    structure = StructureBatch.of(
        [simulator.builder.structure(positions, material, instance, np.zeros(count, dtype=np.int64), None)]
    )
    state = FrameState(
        positions=torch.as_tensor(positions, dtype=torch.float32),
        velocities=torch.zeros(count, 1, 3),
        shape_positions=torch.zeros(0, 3),
        shape_velocities=torch.zeros(0, 1, 3),
        shape_quats=torch.zeros(0, 4),
    )
    params = torch.zeros(1, 0)  # FluidFall has no physical parameters
    graph_s, model_s = [], []
    device = next(model.parameters()).device
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    with torch.no_grad():
        for _ in range(repeats + 1):
            started = synchronized(device)
            graph = simulator.graph(structure, [state], params).to(device)  # built on the CPU, then moved
            built = synchronized(device)
            model(graph)
            graph_s.append(built - started)
            model_s.append(synchronized(device) - built)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    if device.type == "cuda":
        peak = torch.cuda.max_memory_allocated(device) / 2**30
    return {
        "particles": count,
        "relations": int(graph.edge_index.shape[1]),
        "graph_ms": 1000 * float(np.median(graph_s[1:])),
        "model_ms": 1000 * float(np.median(model_s[1:])),
        "gflop": sum(p.flops for p in step_products(model, graph)) / 1e9,
        "peak_gb": peak,
    }


def figure(rows: list[dict], path: Path, title: str) -> None:
    particles = [r["particles"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(particles, [r["model_ms"] for r in rows], "o-", label="model")
    ax.loglog(particles, [r["graph_ms"] for r in rows], "s-", label="graph build")
    first = rows[0]
    ax.loglog(particles, [first["model_ms"] * p / particles[0] for p in particles], "k:", label="linear from the first")
    memory = ax.twinx()
    memory.loglog(particles, [r["peak_gb"] for r in rows], "^--", color="tab:red", label="peak memory")
    memory.set_ylabel("peak resident memory (GB)", color="tab:red")
    ax.set_xlabel("particles")
    ax.set_ylabel("ms per step")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("\n".join(textwrap.wrap(title, 100)), fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


HEADER = ["particles", "relations", "graph ms", "model ms", "model us per relation", "GFLOP", "GFLOP/s", "peak GB"]


def row(r: dict) -> list[str]:
    return [
        str(r["particles"]),
        str(r["relations"]),
        f"{r['graph_ms']:.1f}",
        f"{r['model_ms']:.1f}",
        f"{1000 * r['model_ms'] / r['relations']:.2f}",
        f"{r['gflop']:.1f}",
        f"{r['gflop'] / r['model_ms'] * 1000:.0f}",
        f"{r['peak_gb']:.2f}",
    ]


def scaling_table(results: list[dict]) -> list[str]:
    return table(HEADER, [row(r) for r in results], align=["r"] * len(HEADER))
