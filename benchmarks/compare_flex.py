"""Our simulator against FleX, per scene, on the figures the simulator issue names.

    python benchmarks/compare_flex.py --reference <dir with data_<Env>> [--mode replay|fresh] [--envs ...]
                                      [--out docs/simulator.md]

`replay` (the default) runs our solver on each FleX rollout's own scenario (its frame 0, its recorded
boxes, its plastic parameters; `dpi/sim/replay.py`), so the figures compare the physics on the same
scenes; `fresh` draws new scenes (seeds 1..R, `--rollouts R`) from the env's ranges instead.
For our rollouts and the reference FleX rollouts it prints, side by side: median
nearest-neighbour spacing (first and last frame), mean neighbours within 0.08 m (last frame), each
object's centre-of-mass height and horizontal travel over the rollout, the final spread (std of the
positions, per axis), the first shape's mean speed and, for scenes with fingers, particles within
0.15 m of a finger at the closest grip. Our/FleX ratios outside 0.75..1.25 are marked. With `--out`
the tables, a summary line and the command, date and hardware replace the `compare_flex:<mode>`
section of that Markdown file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from scipy.spatial import cKDTree

from dpi.graph.shapes import box_surface_distance
from dpi.io.flex import import_rollout, rollout_dirs
from dpi.provenance import provenance, replace_section
from dpi.scene import Scene
from dpi.sim.replay import replay
from dpi.sim.scenes import SCENES, shape_extents_of

CONF = Path(__file__).resolve().parents[1] / "conf"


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
        import torch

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", required=True)
    parser.add_argument("--mode", choices=("replay", "fresh"), default="replay")
    parser.add_argument("--rollouts", type=int, default=3, help="fresh scenes per env (--mode fresh)")
    parser.add_argument("--envs", nargs="+", default=list(SCENES))
    parser.add_argument("--overrides", nargs="*", default=[], help="Hydra overrides, e.g. +env.simulator.x=1")
    parser.add_argument("--out", type=Path, help="a Markdown file whose compare_flex:<mode> section to rewrite")
    args = parser.parse_args()
    tables, within, total = [], 0, 0
    for env in args.envs:
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = compose("train", overrides=[f"env={env}", *args.overrides])
        scene = Scene.from_config(cfg.env)
        source = Path(args.reference) / f"data_{cfg.env.original_layout.name}" / "valid"
        recorded = [import_rollout(cfg.env, scene, d, shape_extents_of(env)) for d in rollout_dirs(source)]
        flex = mean_figures(recorded, scene.dt)
        if args.mode == "replay":
            ours = mean_figures([replay(cfg.env, r) for r in recorded], scene.dt)
        else:
            draws = [np.random.default_rng(seed + 1) for seed in range(args.rollouts)]
            ours = mean_figures([SCENES[env].simulate_rollout(cfg.env, rng, 1.0, "numba") for rng in draws], scene.dt)
        table, close = env_table(env, args.mode, ours, flex)
        tables.append(table)
        within, total = within + close, total + len(flex)
        print(f"\n{table}", flush=True)
    how = "each FleX rollout replayed" if args.mode == "replay" else f"{args.rollouts} fresh draws per scene"
    summary = f"{within} of {total} figures within 25% of FleX's 3 rollouts per scene ({how})."
    print(f"\n{summary}")
    if args.out:
        command = "python benchmarks/compare_flex.py " + " ".join(
            a if not a.startswith("/") else "<reference dir>" for a in sys.argv[1:]
        )
        body = "\n\n".join([provenance(command, threads=1), summary, *tables])
        replace_section(args.out, f"compare_flex:{args.mode}", body)


if __name__ == "__main__":
    main()
