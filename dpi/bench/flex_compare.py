"""Our simulator against FleX, per scene, on the figures the simulator issue names: median
nearest-neighbour spacing (first and last frame), mean neighbours within 0.08 m (last frame), each
object's centre-of-mass height and horizontal travel over the rollout, the final spread (std of the
positions, per axis), the first shape's mean speed and, for scenes with fingers, particles within
0.15 m of a finger at the closest grip. Our/FleX ratios outside 0.75..1.25 are marked.

`replay` runs our solver on each FleX rollout's own scenario (its frame 0, its recorded boxes, its
plastic parameters; `dpi/sim/replay.py`), so the figures compare the physics on the same scenes;
`fresh` draws new scenes from the env's ranges instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from dpi.configs import compose_config
from dpi.graph.shapes import box_surface_distance
from dpi.io.flex import import_rollout, rollout_dirs
from dpi.scene import Scene
from dpi.sim.replay import replay
from dpi.sim.scenes import SCENES, shape_extents_of


def figures(rollout, dt: float) -> dict[str, float]:
    p = rollout.positions.astype(np.float64)
    first, last = p[0], p[-1]
    out = {}
    for name, frame in (("spacing_first", first), ("spacing_last", last)):
        out[name] = float(np.median(cKDTree(frame).query(frame, 2)[0][:, 1]))
    out["neighbours_0.08_last"] = float(np.mean([len(n) - 1 for n in cKDTree(last).query_ball_point(last, 0.08)]))
    for obj in np.unique(rollout.instance):
        com = p[:, rollout.instance == obj].mean(1)
        out[f"object{obj}_com_y_first"] = float(com[0, 1])
        out[f"object{obj}_com_y_last"] = float(com[-1, 1])
        out[f"object{obj}_travel_xz"] = float(np.linalg.norm(com[-1, [0, 2]] - com[0, [0, 2]]))
    for axis, name in enumerate("xyz"):
        out[f"spread_{name}_last"] = float(last[:, axis].std())
    if rollout.num_shapes:  # how fast the kinematic shapes move (FluidShake's box, RiceGrip's fingers)
        speed = np.linalg.norm(np.diff(rollout.shape_positions[:, 0], axis=0), axis=1) / dt
        out["shape_speed_mean"] = float(speed.mean())
    if rollout.num_shapes == 2:
        gaps = np.linalg.norm(rollout.shape_positions[:, 0] - rollout.shape_positions[:, 1], axis=1)
        t = int(gaps.argmin())
        d = box_surface_distance(
            torch.as_tensor(p[t]).float(),
            torch.as_tensor(rollout.shape_positions[t]),
            torch.as_tensor(rollout.shape_quats[t]),
            torch.as_tensor(rollout.shape_half_extents),
        )
        out["finger_contacts"] = float((d < 0.15).sum())
    return out


def mean_figures(rollouts, dt: float) -> dict[str, float]:
    table = [figures(r, dt) for r in rollouts]
    return {k: float(np.mean([t[k] for t in table if k in t])) for k in table[0]}


def env_table(env: str, mode: str, ours: dict[str, float], flex: dict[str, float]) -> tuple[str, int]:
    """A Markdown table of one env's figures, and how many are within 25% of FleX."""
    lines = [f"#### {env}", "", "| figure | ours | FleX | ours / FleX |", "| --- | ---: | ---: | ---: |"]
    within = 0
    for key in flex:
        ratio = ours.get(key, np.nan) / flex[key] if flex[key] else np.nan
        close = 0.75 <= ratio <= 1.25
        within += int(close)
        lines.append(
            f"| {key} | {ours.get(key, np.nan):.4g} | {flex[key]:.4g} | {ratio:.2f}{'' if close else ' **off**'} |"
        )
    return "\n".join(lines), within


def compare(env: str, reference: Path, mode: str, rollouts: int, overrides: list[str]) -> tuple[str, int, int]:
    """One env's table, how many figures are within 25% of FleX's, and how many there are."""
    cfg = compose_config("train", [f"env={env}", *overrides])
    scene = Scene.from_config(cfg.env)
    source = Path(reference) / f"data_{cfg.env.original_layout.name}" / "valid"
    recorded = [import_rollout(cfg.env, scene, d, shape_extents_of(env)) for d in rollout_dirs(source)]
    flex = mean_figures(recorded, scene.dt)
    if mode == "replay":
        ours = mean_figures([replay(cfg.env, r) for r in recorded], scene.dt)
    else:
        draws = [np.random.default_rng(seed + 1) for seed in range(rollouts)]
        ours = mean_figures([SCENES[env].simulate_rollout(cfg.env, rng, 1.0, "numba") for rng in draws], scene.dt)
    text, within = env_table(env, mode, ours, flex)
    return text, within, len(flex)
