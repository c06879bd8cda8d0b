"""python -m dpi.import_flex src=<a data_<Env> dir> env=<env> out=<dir>: FleX rollouts to rollout files.

Converts the original DPI-Net layout `<src>/<split>/<rollout>/<frame>.h5` into `<out>/<env>/<split>.h5`
(dpi.io.flex) and prints a JSON summary as its last line.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from dpi.entry import finish
from dpi.errors import exit_on_user_error
from dpi.io.flex import run_import
from dpi.sim.scenes import shape_extents_of


@hydra.main(config_path="pkg://dpi.conf", config_name="import_flex", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    finish(cfg, run_import(cfg, shape_extents_of(cfg.env.name)))


if __name__ == "__main__":
    main()
