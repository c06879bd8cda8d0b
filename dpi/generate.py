"""python -m dpi.generate env=<env> generate.n_rollouts=<R> paths.data_dir=<dir>: simulate rollout files.

Writes `<dir>/<env>/{train,valid}.h5` (dpi.sim.generation) and prints a JSON line last: rollouts,
frames, seconds, rollouts per second.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from dpi.entry import finish, output_dir
from dpi.errors import exit_on_user_error
from dpi.sim.generation import generate


@hydra.main(config_path="pkg://dpi.conf", config_name="generate", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    output_dir(cfg)
    finish(cfg, generate(cfg))


if __name__ == "__main__":
    main()
