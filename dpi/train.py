"""python -m dpi.train env=<env> [model=<model>] [...]: fit a dynamics model (see conf/train.yaml)."""
from __future__ import annotations

import hydra
from omegaconf import DictConfig

from dpi.errors import exit_on_user_error
from dpi.scene import Scene


def train(cfg: DictConfig) -> dict:
    Scene.from_config(cfg.env).with_hierarchy(int(cfg.model.roots), bool(cfg.model.hierarchy))
    raise NotImplementedError("training lands with the model issue")


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    train(cfg)


if __name__ == "__main__":
    main()
