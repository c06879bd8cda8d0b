"""Simulated rollout files of an env (what `python -m dpi.generate` runs).

Rollout k of a split is simulated from a seed derived from (seed, split, k) alone, so any shard or
subset reproduces exactly. Finished rollouts are kept as parts under `<env>/.parts/` until their split
is complete, so an interrupted run picks up where it stopped (the rollout in flight is redone).
Prints a JSON line last: rollouts, frames, seconds, rollouts per second.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from dpi.errors import ConfigError
from dpi.io.rollouts import RolloutFile, RolloutWriter, write_rollouts
from dpi.scene import Scene
from dpi.sim.scenes import SCENES

SPLIT_CODES = {"train": 0, "valid": 1}


def rollout_seed(seed: int, split: str, index: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([int(seed), SPLIT_CODES[split], int(index)])


def split_sizes(total: int, valid_fraction: float, valid_rollouts: int | None = None) -> dict[str, int]:
    """Rollouts per split: `valid_rollouts` valid ones where given, else `valid_fraction` of `total`."""
    if valid_rollouts is None:
        valid_rollouts = max(1, int(round(total * valid_fraction))) if total > 1 else 0
    return {"train": total - valid_rollouts, "valid": valid_rollouts}


def shard_range(count: int, shard: int, num_shards: int) -> range:
    """Contiguous blocks, so shards concatenated in order are the unsharded split."""
    return range(count * shard // num_shards, count * (shard + 1) // num_shards)


def _simulate_part(job: tuple) -> tuple[str, int, int]:
    env_yaml, seed, split, index, scale, backend, part = job
    env = OmegaConf.create(env_yaml)
    sequence = rollout_seed(seed, split, index)
    rollout = SCENES[env.name].simulate_rollout(env, np.random.default_rng(sequence), scale, backend)
    rollout.attrs["seed"] = int(sequence.generate_state(1)[0])
    write_rollouts(part, [rollout], env=env.name, dt=float(env.dt), generator="dpi.generate", config=env_yaml)
    return split, index, rollout.num_frames


def _count(value: Any) -> int | None:
    return None if value is None else int(value)


def _check(cfg: DictConfig) -> None:
    g = cfg.generate
    if cfg.env.name not in SCENES:
        raise ConfigError(f"env.name: no scene script for {cfg.env.name!r} (have {', '.join(SCENES)})")
    if int(g.n_rollouts) < 2:
        raise ConfigError(f"generate.n_rollouts: expected >= 2 (a train and a valid rollout), got {g.n_rollouts}")
    if not 0 < float(g.valid_fraction) < 1:
        raise ConfigError(f"generate.valid_fraction: expected between 0 and 1, got {g.valid_fraction}")
    valid = g.get("valid_rollouts")
    if valid is not None and not 1 <= int(valid) < int(g.n_rollouts):
        raise ConfigError(
            f"generate.valid_rollouts: expected 1 .. n_rollouts - 1 ({int(g.n_rollouts) - 1}), got {valid}"
        )
    if not 0 <= int(g.shard) < int(g.num_shards):
        raise ConfigError(f"generate.shard: expected 0..{int(g.num_shards) - 1}, got {g.shard}")
    if int(g.workers) < 1 or float(g.particle_scale) <= 0:
        raise ConfigError("generate.workers: expected >= 1 and generate.particle_scale > 0")


def generate(cfg: DictConfig) -> dict[str, Any]:
    _check(cfg)
    scene = Scene.from_config(cfg.env)
    g = cfg.generate
    folder = Path(str(cfg.paths.data_dir)) / scene.name
    parts = folder / ".parts"
    parts.mkdir(parents=True, exist_ok=True)
    env_yaml = OmegaConf.to_yaml(cfg.env, resolve=True)
    suffix = "" if int(g.num_shards) == 1 else f"-{int(g.shard)}-of-{int(g.num_shards)}"
    plan = {
        split: list(shard_range(count, int(g.shard), int(g.num_shards)))
        for split, count in split_sizes(
            int(g.n_rollouts), float(g.valid_fraction), _count(g.get("valid_rollouts"))
        ).items()
    }
    part_of = lambda split, index: parts / f"{split}{suffix}-{index:05d}.h5"
    jobs = [
        (env_yaml, int(cfg.seed), split, index, float(g.particle_scale), str(g.backend), part_of(split, index))
        for split, indices in plan.items()
        for index in indices
        if not part_of(split, index).exists()
    ]
    started = time.perf_counter()
    frames = 0
    workers = int(g.workers)
    with (
        tqdm(total=len(jobs), desc=f"generate {scene.name}", unit="rollout") as bar,
        multiprocessing.get_context("spawn").Pool(workers) if workers > 1 else contextlib.nullcontext() as pool,
    ):
        for _, _, count in pool.imap_unordered(_simulate_part, jobs) if pool else map(_simulate_part, jobs):
            frames += count
            bar.update()
    seconds = time.perf_counter() - started
    files = []
    for split, indices in plan.items():
        path = folder / f"{split}{suffix}.h5"
        with RolloutWriter(path, env=scene.name, dt=scene.dt, generator="dpi.generate", config=env_yaml) as writer:
            for index in indices:
                with RolloutFile(part_of(split, index)) as part:
                    writer.add(part.rollout(0))
        files.append(str(path))
        for index in indices:
            part_of(split, index).unlink()
    if not any(parts.iterdir()):
        shutil.rmtree(parts)
    total = sum(len(v) for v in plan.values())
    return {
        "env": scene.name,
        "rollouts": total,
        "simulated": len(jobs),
        "frames": frames,
        "seconds": round(seconds, 2),
        "rollouts_per_second": round(len(jobs) / seconds, 3) if jobs else None,
        "files": files,
    }
