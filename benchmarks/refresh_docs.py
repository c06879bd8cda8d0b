"""Regenerate every generated table and figure in docs/ from the runs named, one command:

    python benchmarks/refresh_docs.py [--typed <run dir> ...] [--seeds <run dir> ...] [--sweeps <sweep dir> ...]
                                      [--table1 <sweep dir or report.json> ...]
                                      [--reference <dir with data_<Env>>] [--data <dir>] [--threads 1]
                                      [--parts ...]

- `--typed`: finished `dpi.train` runs of the envs as typed over seeds (with their constant-velocity runs):
  the `typed` table of docs/results.md (benchmarks/collect_runs.py --seeds), the long-rollout and larger-scene
  benchmark of their learned checkpoints (docs/hard_cases.md, benchmarks/hard_cases.py), and one
  rollout video per env (docs/figures/render/<env>.gif, dpi.render; the `render` section of
  docs/results.md);
- `--seeds`: runs of the envs as typed with several seeds (`seed=<k>`): the `seeds` section of
  docs/hard_cases.md (benchmarks/seed_spread.py), and the long-rollout benchmark then takes every
  one of their checkpoints instead of the typed runs';
- `--table1` and `--sweeps`: the parts of the `table1_cpu` sweep (one sweep dir per env, or the
  report.json of an earlier report of some parts, e.g. docs/figures/table1/report.json) and the
  ablation sweeps' dirs: one report of them all, so that each env's baselines and variants are timed
  in one process, in the `table1` section of docs/sweeps.md (dpi.report);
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
from pathlib import Path

from dpi.bench.refresh import PARTS, ROOT, refresh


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
    refresh(args)


if __name__ == "__main__":
    main()
