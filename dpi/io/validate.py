"""Check rollout files against format version 1: `python -m dpi.io.validate FILE [FILE ...]`.

Prints a JSON line per file (env, rollouts, frames, particles); a bad file ends with one error line
naming the file, rollout and field, and exit status 2.
"""

from __future__ import annotations

import argparse
import json

from dpi.errors import exit_on_user_error
from dpi.io.rollouts import RolloutFile


def summarize(path: str) -> dict:
    with RolloutFile(path) as rollouts:
        frames = particles = 0
        for rollout in rollouts:
            frames += rollout.num_frames
            particles = max(particles, rollout.num_particles)
        return {
            "file": str(path),
            "env": rollouts.env,
            "rollouts": len(rollouts),
            "frames": frames,
            "max_particles": particles,
        }


@exit_on_user_error
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+")
    for path in parser.parse_args(argv).files:
        print(json.dumps(summarize(path), sort_keys=True), flush=True)


if __name__ == "__main__":
    main()
