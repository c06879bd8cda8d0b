"""What `benchmarks/refresh_docs.py` runs: each part as the documented command of its own script (run
from the checkout's root, so each writes its section with the command, date and hardware)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from omegaconf import OmegaConf

from dpi.configs import CONF_DIR
from dpi.evaluation import flex_dir
from dpi.provenance import provenance, replace_section

ROOT = CONF_DIR.parent
PARTS = ("typed", "seeds", "hard_cases", "render", "table1", "simulator", "speed")
DOCS = ROOT / "docs"


def run(*args: str) -> str:
    print("+", " ".join(args), flush=True)
    return subprocess.run([sys.executable, *args], cwd=ROOT, check=True, capture_output=True, text=True).stdout


def learned_checkpoints(runs: list[Path]) -> dict[str, list[Path]]:
    """env -> best.ckpt of each learned run (constant-velocity runs have none), in the order given."""
    found: dict[str, list[Path]] = {}
    for run_dir in runs:
        metrics = json.loads((run_dir / "metrics.json").read_text())
        if metrics.get("checkpoint"):
            found.setdefault(metrics["env"], []).append(Path(metrics["checkpoint"]))
    return found


def speed(reference: Path, checkpoints: dict[str, list[Path]], data: Path) -> None:
    out = "docs/speed.md"
    flex_data = ROOT / "outputs" / "flex-data"
    regroup = "regroup={train: {from: valid, rollouts: [0, 1]}, valid: {from: valid, rollouts: [2]}}"
    for env in ("fluidfall", "boxbath", "fluidshake", "ricegrip"):
        src = flex_dir(reference, OmegaConf.load(ROOT / "conf" / "env" / f"{env}.yaml"))
        run("-m", "dpi.import_flex", f"src={src}", f"env={env}", f"out={flex_data}", regroup)
    run("benchmarks/step_speed.py", "--data", str(flex_data), "--steps", "15", "--threads", "1", "2", "--out", out)
    ckpts = [str(c[0]) for c in checkpoints.values()]
    run("benchmarks/precision.py", "--reference", str(reference), "--checkpoints", *ckpts, "--out", out)
    run("benchmarks/scaling.py", "--out", out, "--figure", "docs/figures/scaling.png")
    if ckpts:
        batches = ("--batches", "1", "10", "20", "--repeats", "2", "--threads", "1", "2")
        run("benchmarks/batched_rollouts.py", "--checkpoints", *ckpts, *batches, "--out", out)
        run("benchmarks/train_speed.py", "--data", str(data), "--envs", *sorted(checkpoints), "--out", out)


def render_videos(checkpoints: dict[str, list[Path]], reference: Path | None, threads: int) -> None:
    folder = DOCS / "figures" / "render"
    lines = []
    for env, (ckpt, *_) in sorted(checkpoints.items()):
        source = ["flex=true", f"reference_dir={reference}"] if reference else []
        out = folder / f"{env}.gif"
        args = [f"ckpt={ckpt}", *source, "rollout=0", "dpi=50", "stride=3", "fps=10", f"threads={threads}"]
        printed = run("-m", "dpi.render", *args, f"out={out}", f"paths.output_dir={ROOT / 'outputs' / 'render'}")
        result = json.loads(printed.strip().splitlines()[-1])
        lines.append(
            f"| {env} | ![{env}](figures/render/{env}.gif) | {result['rollout_mse']:.3g} | "
            f"{result['render_seconds']:.1f} s for {result['frames']} frames |"
        )
    command = "python -m dpi.render ckpt=<run dir>/checkpoints/best.ckpt " + ("flex=true " if reference else "")
    command += "rollout=0 dpi=50 stride=3 fps=10 out=docs/figures/render/<env>.gif"
    body = "\n".join(
        [
            provenance(command, threads),
            "",
            "Ground truth, prediction and per-particle error of each env's typed run on "
            + ("FleX's rollout 0" if reference else "its valid rollout 0")
            + " (every third frame; still strips beside as `<env>.png`).",
            "",
            "| env | rollout | rollout MSE (m²) | rendering |",
            "| --- | --- | ---: | --- |",
            *lines,
        ]
    )
    replace_section(DOCS / "results.md", "render", body)


def refresh(args: argparse.Namespace) -> None:
    """Every part that `args` (refresh_docs.py's arguments) allow, in order."""
    parts = set(args.parts)
    checkpoints = learned_checkpoints(args.typed)
    if args.typed and "typed" in parts:
        run(
            "benchmarks/collect_runs.py",
            *map(str, args.typed),
            "--seeds",
            "--out",
            "docs/results.md",
            "--section",
            "typed",
        )
    if args.seeds and "seeds" in parts:
        flex = ["--reference", str(args.reference)] if args.reference else []
        run("benchmarks/seed_spread.py", *map(str, args.seeds), *flex, "--out", "docs/hard_cases.md")
    long_rollouts = learned_checkpoints(args.seeds) or checkpoints
    if long_rollouts and "hard_cases" in parts:
        ckpts = [str(c) for env in sorted(long_rollouts) for c in long_rollouts[env]]
        run("benchmarks/hard_cases.py", "--checkpoints", *ckpts, "--rollouts", "3", "--out", "docs/hard_cases.md")
    if checkpoints and "render" in parts:
        render_videos(checkpoints, args.reference, args.threads)
    if (args.table1 or args.sweeps) and "table1" in parts:
        inputs = "inputs=[" + ",".join(str(s) for s in [*args.table1, *args.sweeps]) + "]"
        docs = ("docs=docs/sweeps.md", "section=table1")
        run("-m", "dpi.report", inputs, *docs, f"threads={args.threads}", "timing.repeats=5")
    if args.reference and "simulator" in parts:
        for mode in ("replay", "fresh"):
            extra = ["--rollouts", "10"] if mode == "fresh" else []
            run(
                "benchmarks/compare_flex.py",
                "--reference",
                str(args.reference),
                "--mode",
                mode,
                *extra,
                "--out",
                "docs/simulator.md",
            )
    if args.reference and "speed" in parts:
        speed(args.reference, checkpoints, args.data)
