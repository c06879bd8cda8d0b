"""What one RiceGrip grip tells about the physical parameters, in the simulator and to a learned model
(dpi/bench/identifiability.py says what each column measures).

    python benchmarks/identifiability.py --checkpoint <ricegrip ckpt> [--episodes 6] [--values 9]
        [--out docs/control.md]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dpi.bench.identifiability import episode_errors, grip_planner, identifiability_table
from dpi.entry import setup_process
from dpi.errors import exit_on_user_error
from dpi.provenance import provenance, replace_section


@exit_on_user_error
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--values", type=int, default=9, help="points over each parameter's range")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    setup_process(args.threads)
    env, planner = grip_planner(args.checkpoint, grips=1)
    points = np.linspace(0.0, 1.0, args.values)
    per_episode = [episode_errors(k, env, planner, points) for k in tqdm(range(args.episodes), "episodes")]
    command = (
        f"python benchmarks/identifiability.py --checkpoint <checkpoint> --episodes {args.episodes} "
        f"--values {args.values}"
    )
    text = "\n".join([provenance(command, args.threads), "", *identifiability_table(per_episode, points)])
    print(text)
    if args.out:
        replace_section(args.out, "identifiability", text)


if __name__ == "__main__":
    main()
