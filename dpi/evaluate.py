"""python -m dpi.evaluate ckpt=<ckpt> [data=<dir> | flex=true] [split=valid]: rollout metrics of a checkpoint.

`ckpt` is a project checkpoint (`.ckpt`, which carries its env, model and train statistics) or an
original DPI-Net state_dict (`.pth`, read with `env=` and `model=` settings). `data` is a project data dir
(`<data>/<env>/<split>.h5`) or an original per-frame layout dir (`<data>/<split>/<rollout>/<frame>.h5`);
`flex=true` picks the env's FleX rollouts in `reference_dir`. A project checkpoint is normalised by its
own statistics; an original one by the layout's `stat.h5` (else the train split's statistics).
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from dpi.entry import finish, output_dir
from dpi.errors import exit_on_user_error
from dpi.experiments.checkpoint_metrics import evaluate


@hydra.main(config_path="pkg://dpi.conf", config_name="evaluate", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    output_dir(cfg)
    finish(cfg, evaluate(cfg))


if __name__ == "__main__":
    main()
