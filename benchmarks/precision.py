"""bf16 against float32: rollout MSE and model milliseconds per step, for the same weights.

    python benchmarks/precision.py --reference <dir with data_<Env> and checkpoints/>
        [--checkpoints <run>/checkpoints/best.ckpt ...] [--threads 1] [--device cpu|cuda] [--out docs/results.md]

The released FluidFall checkpoint rolls out its own FleX rollouts (normalised by their stat.h5); each
project checkpoint rolls out its env's FleX rollouts (`dpi.evaluate flex=true`). Each is evaluated at
`precision=float32` and `precision=bf16` (`dpi.evaluate`, one process), float32 first.
With `--out` the table replaces the `precision` section of that Markdown file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from hydra import compose, initialize_config_dir

from dpi.evaluate import evaluate
from dpi.provenance import provenance, replace_section, shown_command

CONF = Path(__file__).resolve().parents[1] / "conf"
RELEASED = "checkpoints/FluidFall_net_epoch_12_iter_180000.pth"


def runs(reference: Path, checkpoints: list[Path]) -> list[tuple[str, list[str]]]:
    """(label, dpi.evaluate overrides) per model."""
    released = [
        f"ckpt={reference / RELEASED}",
        "env=fluidfall",
        "model.roots=0",
        f"data={reference / 'data_FluidFall'}",
    ]
    listed = [("released FluidFall (paper sizes)", released)]
    for ckpt in checkpoints:
        listed.append(
            (f"{ckpt.parent.parent.name} (CPU recipe)", [f"ckpt={ckpt}", "flex=true", f"reference_dir={reference}"])
        )
    return listed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, required=True)
    parser.add_argument("--checkpoints", type=Path, nargs="*", default=[])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--device", default="cpu", help="where the models run (cpu, cuda)")
    parser.add_argument("--out", type=Path, help="a Markdown file whose precision section to rewrite")
    args = parser.parse_args()
    lines = [
        "| model | env | FleX rollouts | rollout MSE float32 | bf16 | bf16 / float32 | model ms float32 | bf16 "
        "| speed-up |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    print("\n".join(lines), flush=True)
    for label, overrides in runs(args.reference, args.checkpoints):
        results = {}
        for precision in ("float32", "bf16"):
            with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
                cfg = compose(
                    "evaluate",
                    overrides=[
                        *overrides,
                        f"precision={precision}",
                        f"threads={args.threads}",
                        f"device={args.device}",
                    ],
                )
            results[precision] = evaluate(cfg)
        full, low = results["float32"], results["bf16"]
        lines.append(
            f"| {label} | {full['env']} | {full['rollouts']} | {full['rollout_mse']:.3e} | {low['rollout_mse']:.3e} | "
            f"{low['rollout_mse'] / full['rollout_mse']:.2f} | {full['model_ms_per_step']:.1f} | "
            f"{low['model_ms_per_step']:.1f} | {full['model_ms_per_step'] / low['model_ms_per_step']:.2f}x |"
        )
        print(lines[-1], flush=True)
    if args.out:
        run_name = lambda a: f"<{Path(a).parent.parent.name}>" if a.endswith(".ckpt") else a  # noqa: E731
        command = shown_command("benchmarks/precision.py", {"--reference": "<reference dir>"}, run_name)
        replace_section(args.out, "precision", provenance(command, args.threads) + "\n\n" + "\n".join(lines))


if __name__ == "__main__":
    main()
