"""Trained checkpoints on cases harder than their training data: rollouts 10x as long, and scenes with
2x and 4x the particles (larger objects at the same spacing).

For each env, fresh rollouts are simulated once with its sampler as `conf/env` has it (seeds 1000+i):
`factor` times the training length, and the training length with the larger scenes of `LARGER`.
Each checkpoint (several per env, such as seeds, share the scenes) rolls them out open loop (shapes
following the simulator): the rollout MSE over the training length and over the whole long rollout,
the MSE at 1x, 2x, 5x and 10x the training length, the fraction of rollouts that diverged (a position
not finite, or a last-step MSE above `DIVERGED`, 1 m^2: particles metres outside every scene), the
fraction that stayed physical (`dpi/bench/physical.py`: within one particle spacing of the scene's
bounds at every step, the last frame's spacing and neighbour counts within 25% of the truth's) with the
farthest any particle got outside, the lowest and highest over the rollouts of the last frame's spacing and
neighbour count over the truth's, and the rollout MSE of the larger scenes beside the training size.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from dpi.bench.physical import check_rollout  # noqa: E402
from dpi.configs import env_config  # noqa: E402
from dpi.experiments.tables import DIVERGED  # noqa: E402
from dpi.metrics import step_mse  # noqa: E402
from dpi.sim.scenes import SCENES  # noqa: E402
from dpi.simulator import LearnedSimulator  # noqa: E402

# Larger objects at the same particle spacing, as env overrides: (about 2x, about 4x) the particles.
LARGER = {
    "fluidfall": (
        {"randomization.small_drop.cube": 5, "randomization.large_drop.cube": 6},  # 341 particles (189)
        {"randomization.small_drop.cube": 6, "randomization.large_drop.cube": 8},  # 728
    ),
    "boxbath": (  # the block fills the bath's depth (8 particles) already: it grows in x and height
        {
            "randomization.fluid.block": [10, 23, 8],
            "randomization.cube.side": 5,
            "randomization.cube.centre_x": [0.75, 1.05],
        },
        {
            "randomization.fluid.block": [12, 40, 8],
            "randomization.cube.side": 6,
            "randomization.cube.centre_x": [0.85, 1.05],
        },
    ),
    "fluidshake": (
        {"randomization.dim_x": [13, 14], "randomization.dim_y": [19, 24], "randomization.dim_z": 4},  # ~2.1x
        {"randomization.dim_x": [16, 17], "randomization.dim_y": [24, 30], "randomization.dim_z": 5},  # ~4.1x
    ),
    "ricegrip": (  # the fingers open and close as much wider as the cuboid is
        {"randomization.dims": [10, 13], "finger.rest_distance": 2.27, "randomization.grip_gap": [0.88, 1.26]},
        {"randomization.dims": [13, 16], "finger.rest_distance": 2.86, "randomization.grip_gap": [1.11, 1.59]},
    ),
}


def with_overrides(env: dict, overrides: dict) -> dict:
    cfg = OmegaConf.create(env)
    for key, value in overrides.items():
        OmegaConf.update(cfg, key, value)
    return cfg


def simulate(env, rollouts: int):
    scene = SCENES[env.name]
    return [scene.simulate_rollout(env, np.random.default_rng(1000 + i), 1.0, "numba") for i in range(rollouts)]


def predictions(model, rollouts) -> list[np.ndarray]:
    """Each rollout predicted open loop (T, N, 3); +inf from where it diverged."""
    simulator = LearnedSimulator(model)
    return [simulator.rollout([r])[0].positions for r in rollouts]


def per_step_errors(predicted: list[np.ndarray], rollouts) -> np.ndarray:
    """MSE per step of each predicted rollout (R, T); +inf from where a rollout diverged."""
    return np.stack([step_mse(p, r.positions) for p, r in zip(predicted, rollouts)])


def scenes_for(name: str, rollouts: int, factor: int) -> dict:
    """An env's test scenes, simulated once for every checkpoint of that env: `long` (`factor` times the
    training length) and the larger scenes of `LARGER` (`2x`, `4x`) at the training length."""
    env = env_config(name)  # as conf/ has it now (the simulator may be newer than a checkpoint)
    scenes = {"env": env, "long": simulate(with_overrides(env, {"frames": int(env["frames"]) * factor}), rollouts)}
    for k, overrides in enumerate(LARGER[name]):
        scenes[f"{2 ** (k + 1)}x"] = simulate(with_overrides(env, overrides), rollouts)
    return scenes


def measure(checkpoint: Path, model: torch.nn.Module, scenes: dict, factor: int) -> dict:
    env, long = scenes["env"], scenes["long"]
    frames = int(env["frames"])
    predicted = predictions(model, long)
    errors = per_step_errors(predicted, long)
    container = bool(env.get("container", False))
    checks = [check_rollout(p, r, env["boundary"], container) for p, r in zip(predicted, long)]
    finite = np.isfinite(errors).all(1)
    lost = ~finite | (errors[:, -1] > DIVERGED)
    mean = errors.mean(0)  # +inf where any rollout diverged
    out = {
        "env": env["name"],
        "seed": seed_of(checkpoint),
        "checkpoint": str(checkpoint),
        "particles": long[0].positions.shape[1],
        "frames": frames,
        "rollouts": len(long),
        "per_step": mean,
        "mse_trained_length": float(errors[:, 1:frames].mean()),
        "mse_long": float(errors[:, 1:].mean()),
        **{f"mse_at_{k}x": float(mean[min(k * frames, len(mean)) - 1]) for k in (1, 2, 5, factor)},
        "diverged": float(lost.mean()),
        "physical": float(np.mean([c["physical"] for c in checks])),
        "outside_m": max(c["outside_m"] for c in checks),
        "last_spacing_ratio": [c["last_spacing_ratio"] for c in checks],
        "last_neighbours_ratio": [c["last_neighbours_ratio"] for c in checks],
    }
    # The training size is the long rollouts' first `frames` frames: the samplers draw a scene's start
    # before its frames, so those are the frames a rollout of the training length would have.
    out["particles_1x"], out["mse_1x"] = out["particles"], out["mse_trained_length"]
    for name in ("2x", "4x"):
        out[f"particles_{name}"] = int(np.mean([r.positions.shape[1] for r in scenes[name]]))
        out[f"mse_{name}"] = float(per_step_errors(predictions(model, scenes[name]), scenes[name])[:, 1:].mean())
    return out


def seed_of(checkpoint: Path) -> int | None:
    """The seed of a checkpoint's run (its Hydra config), None where the run dir has none."""
    config = checkpoint.parent.parent / ".hydra" / "config.yaml"
    return int(OmegaConf.load(config).get("seed", 0)) if config.is_file() else None


def trained_by(checkpoint: Path) -> str:
    """The `dpi.train` command of a checkpoint's run dir (its Hydra overrides, paths left out)."""
    overrides = checkpoint.parent.parent / ".hydra" / "overrides.yaml"
    if not overrides.is_file():
        return checkpoint.name
    listed = yaml.safe_load(overrides.read_text()) or []  # as typed: OmegaConf would resolve ${...}
    shown = [o for o in listed if not o.startswith(("paths.", "hydra.", "+callbacks."))]
    return f"{checkpoint.name} of python -m dpi.train " + " ".join(map(str, shown))


def label(result: dict) -> str:
    return result["env"] if result["seed"] is None else f"{result['env']} ({result['seed']})"


def ratio_range(ratios: list[float]) -> str:
    """The lowest and highest of the rollouts' ratios ("nan" where any rollout's last frame is not finite)."""
    finite = [r for r in ratios if np.isfinite(r)]
    if len(finite) < len(ratios) or not finite:
        return "nan"
    low, high = min(finite), max(finite)
    return f"{low:.2f}" if f"{low:.2f}" == f"{high:.2f}" else f"{low:.2f}-{high:.2f}"


def table(results: list[dict], factor: int) -> str:
    head = (
        f"| env (seed) | particles | rollout MSE, training length | rollout MSE, {factor}x "
        f"| MSE at 1x / 2x / 5x / {factor}x | diverged (not finite, or last MSE > {DIVERGED:g} m²) "
        "| physical (farthest outside, m) | last frame's spacing / neighbours over the truth's "
        "| rollout MSE at 1x / 2x / 4x particles (particles) |"
    )
    lines = [head, "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- | --- |"]
    for r in results:
        at = " / ".join(f"{r[f'mse_at_{k}x']:.3g}" for k in (1, 2, 5, factor))
        sizes = " / ".join(f"{r[f'mse_{n}']:.3g}" for n in ("1x", "2x", "4x"))
        counts = " / ".join(str(r[f"particles_{n}"]) for n in ("1x", "2x", "4x"))
        lines.append(
            f"| {label(r)} | {r['particles']} | {r['mse_trained_length']:.3g} | {r['mse_long']:.3g} | {at} "
            f"| {r['diverged']:.0%} of {r['rollouts']} | {r['physical']:.0%} ({r['outside_m']:.3g}) "
            f"| {ratio_range(r['last_spacing_ratio'])} / {ratio_range(r['last_neighbours_ratio'])} "
            f"| {sizes} ({counts}) |"
        )
    return "\n".join(lines)


def plot(results: list[dict], path: Path, caption: str) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    for r in results:
        steps = np.arange(len(r["per_step"])) / r["frames"]
        ax.semilogy(steps[1:], r["per_step"][1:], label=label(r))
    ax.axvline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("step / training rollout length")
    ax.set_ylabel("MSE (m$^2$), mean over rollouts")
    ax.set_title("Rollouts 10x the training length", fontsize=10)
    ax.legend(fontsize=8)
    fig.text(0.01, 0.01, textwrap.fill(caption, 160), fontsize=6)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
