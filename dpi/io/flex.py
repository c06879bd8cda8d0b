"""The original DPI-Net (FleX) per-frame layout: reading its rollouts, and converting them to rollout files.

The layout is `<src>/<split>/<rollout>/<frame>.h5`; each frame file holds `positions` (the last S rows
are the kinematic shapes; a plastic scene stores [rest xyz, actual xyz] in 6 columns), `velocities`,
`shape_quats`, `clusters` and `scene_params` (docs/format.md). The files do not store the shapes' sizes:
the caller passes them as `ShapeExtents` (the scene scripts know their construction).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from dpi.errors import UserError
from dpi.io.rollouts import Rollout, RolloutFile, RolloutWriter
from dpi.materials import Material
from dpi.scene import Scene


class LayoutError(UserError):
    """The source directory does not hold the original layout the env describes."""


# The shapes' half extents (S, 3) of a rollout from the env config, its scene parameters and S.
ShapeExtents = Callable[[DictConfig, dict[str, float], int], np.ndarray]


def _read_frame(path: Path) -> dict[str, np.ndarray]:
    try:
        with h5py.File(path, "r") as f:
            return {name: f[name][()] for name in f.keys()}
    except OSError as error:
        raise LayoutError(f"{path}: unreadable frame file: {error}") from None


def _frame_paths(rollout_dir: Path, frames: int) -> list[Path]:
    paths = [rollout_dir / f"{t}.h5" for t in range(frames)]
    missing = [p.name for p in paths if not p.is_file()]
    if missing:
        raise LayoutError(
            f"{rollout_dir}: missing frame files {missing[:5]}{' ...' if len(missing) > 5 else ''} "
            f"(env.frames = {frames})"
        )
    return paths


def _scene_params(env: DictConfig, frame: dict[str, np.ndarray], where: Path) -> dict[str, float]:
    names = list(env.original_layout.scene_params)
    if not names:
        return {}
    values = frame.get("scene_params")
    if values is None or values.shape != (len(names),):
        got = None if values is None else values.shape
        raise LayoutError(f"{where}: scene_params: expected shape ({len(names)},), got {got}")
    params = {name: float(v) for name, v in zip(names, values)}
    for name in list(params):
        if name.endswith("_x1000"):
            params[name[: -len("_x1000")]] = params.pop(name) / 1000.0
    return params


def _object_ranges(env: DictConfig, num_particles: int, where: Path) -> list[tuple[int, int]]:
    counts = list(env.original_layout.object_particles)
    known = sum(c for c in counts if c is not None)
    if counts.count(None) > 1 or (None not in counts and known != num_particles) or known > num_particles:
        raise LayoutError(
            f"{where}: positions: {num_particles} particles do not split into the objects "
            f"{counts} of env.original_layout.object_particles"
        )
    counts = [num_particles - known if c is None else c for c in counts]
    starts = np.cumsum([0] + counts)
    return [(int(a), int(b)) for a, b in zip(starts[:-1], starts[1:])]


def import_rollout(env: DictConfig, scene: Scene, rollout_dir: Path, shape_extents: ShapeExtents | None) -> Rollout:
    """Convert one original rollout directory into a Rollout."""
    frames = [_read_frame(p) for p in _frame_paths(rollout_dir, scene.frames)]
    first = rollout_dir / "0.h5"
    columns = 6 if scene.has_plastic else 3
    rows = frames[0].get("positions")
    if rows is None:
        raise LayoutError(f"{first}: positions: missing dataset")
    num_shapes = scene.num_shapes
    for t, frame in enumerate(frames):
        got = frame.get("positions")
        if got is None or got.ndim != 2 or got.shape != (rows.shape[0], columns):
            raise LayoutError(
                f"{rollout_dir / f'{t}.h5'}: positions: expected shape ({rows.shape[0]}, {columns})"
                f"{' as in frame 0' if t else ''}, "
                f"got {None if got is None else got.shape}"
            )
    num_particles = rows.shape[0] - num_shapes
    if num_particles <= 0:
        raise LayoutError(f"{first}: positions: {rows.shape[0]} rows cannot hold {num_shapes} shapes and particles")
    stacked = np.stack([f["positions"] for f in frames]).astype(np.float32)  # (T, N + S, C)
    particles = stacked[:, :num_particles]
    rollout = Rollout(
        positions=np.ascontiguousarray(particles[..., -3:]),
        material=np.zeros(num_particles, np.int8),
        instance=np.zeros(num_particles, np.int32),
        clusters=np.full(num_particles, -1, np.int32),
    )
    if scene.has_plastic:
        rollout.rest_positions = np.ascontiguousarray(particles[..., :3])
    velocities = frames[0].get("velocities")
    if velocities is not None and np.any(velocities[:num_particles] != 0):
        # FleX ran a few frames before recording, so frame 0 moves; keep the recorded velocities.
        rollout.velocities = np.stack([f["velocities"][:num_particles, -3:] for f in frames]).astype(np.float32)

    params = _scene_params(env, frames[0], first)
    for index, ((start, stop), obj) in enumerate(zip(_object_ranges(env, num_particles, first), scene.objects)):
        rollout.material[start:stop] = obj.material
        rollout.instance[start:stop] = index
        if obj.hierarchy:
            rollout.clusters[start:stop] = _clusters(frames[0], stop - start, first)

    if num_shapes:
        quats = [f.get("shape_quats") for f in frames]
        if any(q is None or q.shape != (num_shapes, 4) for q in quats):
            raise LayoutError(f"{rollout_dir}: shape_quats: expected shape ({num_shapes}, 4) in every frame")
        rollout.shape_positions = np.ascontiguousarray(stacked[:, num_particles:, -3:])
        rollout.shape_quats = np.stack(quats).astype(np.float32)
        if shape_extents is None:
            raise LayoutError(f"{rollout_dir}: env {scene.name} has {num_shapes} shapes but no rule for their sizes")
        rollout.shape_half_extents = np.asarray(shape_extents(env, params, num_shapes)).astype(np.float32)
    rollout.attrs = {"seed": -1, "source": str(rollout_dir), **params}
    return rollout


def _clusters(frame: dict[str, np.ndarray], count: int, where: Path) -> np.ndarray:
    clusters = frame.get("clusters")
    if clusters is None or clusters.size != count:
        raise LayoutError(
            f"{where}: clusters: expected {count} cluster labels, got {None if clusters is None else clusters.shape}"
        )
    return clusters.reshape(-1).astype(np.int32)


def rollout_dirs(split_dir: Path) -> list[Path]:
    dirs = [p for p in split_dir.iterdir() if p.is_dir() and p.name.isdigit()]
    ids = sorted(int(p.name) for p in dirs)
    if not ids:
        raise LayoutError(f"{split_dir}: no rollout directories")
    if ids != list(range(len(ids))):
        raise LayoutError(f"{split_dir}: rollout directories must be 0..R-1, got {ids[:10]}")
    return [split_dir / str(i) for i in ids]


def _plan(cfg: DictConfig, src: Path) -> dict[str, list[Path]]:
    """Output split -> source rollout dirs: each present split as it is, or as `regroup` says."""
    if cfg.get("regroup"):
        plan = {}
        for split, group in cfg.regroup.items():
            dirs = rollout_dirs(src / group["from"])
            wanted = list(group.rollouts)
            if any(not 0 <= r < len(dirs) for r in wanted):
                raise LayoutError(
                    f"regroup.{split}.rollouts: {wanted} outside 0..{len(dirs) - 1} of {src / group['from']}"
                )
            plan[split] = [dirs[r] for r in wanted]
        return plan
    splits = [s for s in cfg.splits if (src / s).is_dir()]
    if not splits:
        raise LayoutError(f"src={src}: none of the split directories {list(cfg.splits)} exists")
    return {split: rollout_dirs(src / split) for split in splits}


def run_import(cfg: DictConfig, shape_extents: ShapeExtents | None) -> dict[str, Any]:
    """Write `<out>/<env>/<split>.h5` from `<src>`, as `cfg` (conf/import_flex.yaml) says; a JSON-able summary."""
    scene = Scene.from_config(cfg.env)
    src, out = Path(str(cfg.src)), Path(str(cfg.out))
    if not src.is_dir():
        raise LayoutError(f"src={src}: no such directory")
    plan = _plan(cfg, src)
    env_yaml = OmegaConf.to_yaml(cfg.env)
    summary: dict[str, Any] = {"env": scene.name, "rollouts": 0, "frames": 0, "particles": {}, "shapes": 0, "files": []}
    for split, sources in plan.items():
        path = out / scene.name / f"{split}.h5"
        with RolloutWriter(
            path, env=scene.name, dt=scene.dt, generator=f"flex via dpi.import_flex ({src})", config=env_yaml
        ) as writer:
            for rollout_dir in tqdm(sources, desc=f"import {scene.name}/{split}", unit="rollout"):
                rollout = import_rollout(cfg.env, scene, rollout_dir, shape_extents)
                writer.add(rollout)
                _count(summary, rollout)
        with RolloutFile(path) as written:
            written.validate()
        summary["files"].append(str(path))
    return summary


def _count(summary: dict[str, Any], rollout: Rollout) -> None:
    summary["rollouts"] += 1
    summary["frames"] += rollout.num_frames
    summary["shapes"] = rollout.num_shapes
    for code in np.unique(rollout.material):
        name = Material(int(code)).label
        n = int((rollout.material == code).sum())
        low, high = summary["particles"].get(name, (n, n))
        summary["particles"][name] = [min(low, n), max(high, n)]
