"""Regenerate every generated table and figure in docs/ from the runs named, one command:

    python benchmarks/refresh_docs.py [--typed <run dir> ...] [--seeds <run dir> ...] [--sweeps <sweep dir> ...]
                                      [--table1 <sweep dir or report.json> ...]
                                      [--reference <dir with data_<Env>>] [--data <dir>] [--threads 1]
                                      [--parts ...]

- `--typed`: finished `dpi.train` runs of the envs as typed (with their constant-velocity runs):
  the `typed` table of docs/results.md (benchmarks/collect_runs.py), the long-rollout and larger-scene
  benchmark of their learned checkpoints (docs/hard_cases.md, benchmarks/hard_cases.py), and one
  rollout video per env (docs/figures/render/<env>.gif, dpi.render; the `render` section of
  docs/results.md);
- `--seeds`: runs of the envs as typed with several seeds (`seed=<k>`): the `seeds` section of
  docs/hard_cases.md (benchmarks/seed_spread.py), and the long-rollout benchmark then takes every
  one of their checkpoints instead of the typed runs';
- `--table1` and `--sweeps`: the parts of the `table1_cpu` sweep (one sweep dir per env, or the
  report.json of an earlier report of some parts, e.g. docs/figures/table1/report.json) and the
  ablation sweeps' dirs: one report of them all, so that each env's baselines and variants are timed
  in one process, in the `table1` section of docs/results.md (dpi.report);
- `--reference`: the FleX rollouts: the simulator comparison of docs/simulator.md (replays and fresh
  draws, benchmarks/compare_flex.py); videos then show FleX's rollout 0;
- `speed` (with `--reference`; the typed runs' checkpoints and data where given): docs/speed.md, the
  step times against the reference and the floor at 1 and 2 threads (benchmarks/step_speed.py on the
  imported FleX rollouts), bf16's cost (precision.py), the scaling figure (scaling.py), rollouts
  advanced together (batched_rollouts.py) and training throughput on `--data` (train_speed.py).

Each part runs the documented command of its own script, which writes its section with the command,
date and hardware; `--parts` picks some of typed, seeds, hard_cases, render, table1, simulator, speed
(default: all that the given inputs allow).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from omegaconf import OmegaConf

from dpi.evaluation import flex_dir
from dpi.provenance import provenance, replace_section

ROOT = Path(__file__).resolve().parents[1]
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
    command = "python -m dpi.render ckpt=<the run's best.ckpt> " + ("flex=true " if reference else "")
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--typed", nargs="*", type=Path, default=[])
    parser.add_argument("--seeds", nargs="*", type=Path, default=[])
    parser.add_argument("--sweeps", nargs="*", type=Path, default=[])
    parser.add_argument("--table1", nargs="*", type=Path, default=[])
    parser.add_argument("--reference", type=Path)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--data", type=Path, default=ROOT / "data", help="the typed runs' data dir (train_speed)")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    args = parser.parse_args()
    parts = set(args.parts)
    checkpoints = learned_checkpoints(args.typed)
    if args.typed and "typed" in parts:
        run("benchmarks/collect_runs.py", *map(str, args.typed), "--out", "docs/results.md", "--section", "typed")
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
        docs = ("docs=docs/results.md", "section=table1")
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


if __name__ == "__main__":
    main()
