"""python -m dpi.train env=<env> [model=<model>] [...]: fit, checkpoint, roll out the valid split.

Creates the env's rollout files first when there are none (see `ensure_data`).
Prints the metrics JSON (also in <run dir>/metrics.json) as its last line.
"""
from __future__ import annotations

import time
from pathlib import Path

import hydra
import lightning.pytorch as pl
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from dpi.entry import finish, output_dir
from dpi.errors import UserError, exit_on_user_error
from dpi.evaluate import evaluate_split
from dpi.scene import Scene

GENERATE_CONFIG = Path(__file__).resolve().parents[1] / "conf" / "generate.yaml"


def _children(group: DictConfig | None) -> list:
    """Instantiate the named children of a logger or callbacks group (a null child is switched off)."""
    return [instantiate(child) for child in (group or {}).values() if child is not None]


def ensure_data(cfg: DictConfig) -> None:
    """Create the env's rollout files when there are none: simulated, or imported from FleX."""
    folder = Path(str(cfg.paths.data_dir)) / cfg.env.name
    if any(folder.glob("train*.h5")) or any(folder.glob("valid*.h5")):
        return
    if cfg.bootstrap == "simulate":
        from dpi.generate import generate

        print(f"no rollout files in {folder}: simulating {cfg.bootstrap_rollouts} rollouts", flush=True)
        settings = OmegaConf.load(GENERATE_CONFIG).generate  # the generator's own defaults
        settings.n_rollouts = int(cfg.bootstrap_rollouts)
        generate(OmegaConf.create({"env": OmegaConf.to_container(cfg.env, resolve=True), "seed": int(cfg.seed),
                                   "paths": {"data_dir": str(cfg.paths.data_dir)}, "generate": settings}))
        return
    if cfg.bootstrap != "reference":
        raise UserError(f"bootstrap: expected simulate or reference, got {cfg.bootstrap!r}")
    source = Path(str(cfg.reference_dir)) / f"data_{cfg.env.original_layout.name}"
    if not (source / "valid").is_dir():
        raise UserError(f"reference_dir: no FleX rollouts at {source}")
    from dpi.io.import_dpinet import rollout_dirs, run_import

    count = len(rollout_dirs(source / "valid"))
    if count < 2:
        raise UserError(f"{source}/valid: {count} rollout; a train and a valid split need 2")
    regroup = {"train": {"from": "valid", "rollouts": list(range(count - 1))},
               "valid": {"from": "valid", "rollouts": [count - 1]}}
    print(f"no rollout files in {folder}: importing the reference FleX rollouts from {source}", flush=True)
    run_import(OmegaConf.create({"env": OmegaConf.to_container(cfg.env, resolve=True), "src": str(source),
                                 "out": str(cfg.paths.data_dir), "splits": [], "regroup": regroup}))


def train(cfg: DictConfig) -> dict:
    Scene.from_config(cfg.env).with_hierarchy(int(cfg.model.roots), bool(cfg.model.hierarchy),
                                              bool(cfg.model.hierarchy_all))
    pl.seed_everything(int(cfg.seed), workers=True)
    torch.set_num_threads(int(cfg.threads))
    ensure_data(cfg)
    datamodule = instantiate(cfg.datamodule)
    datamodule.setup("fit")
    env, model = OmegaConf.to_container(cfg.env, resolve=True), OmegaConf.to_container(cfg.model, resolve=True)
    task = instantiate(cfg.task)(env=env, model=model, stats=datamodule.stats)
    loggers = _children(cfg.get("logger"))
    trainer = instantiate(cfg.trainer, logger=loggers or False, callbacks=_children(cfg.get("callbacks")))
    started = time.perf_counter()
    learns = any(p.requires_grad for p in task.parameters())
    if learns:
        trainer.fit(task, datamodule=datamodule)
    seconds = time.perf_counter() - started
    checkpoint = _best_checkpoint(trainer) if learns else None
    if checkpoint is not None:
        task = type(task).load_from_checkpoint(checkpoint, map_location="cpu")
    result = evaluate_split(task.model, datamodule.builder, datamodule.rollouts["valid"],
                            max_rollouts=cfg.get("eval_rollouts"))
    result.update(env=datamodule.scene.name, model=cfg.model.name, train_seconds=round(seconds, 1),
                  train_steps=int(trainer.global_step), checkpoint=None if checkpoint is None else str(checkpoint),
                  parameters=sum(p.numel() for p in task.parameters()))
    _close_loggers(loggers)
    return result


def _best_checkpoint(trainer: pl.Trainer) -> Path | None:
    callback = trainer.checkpoint_callback
    if callback is None:
        return None
    best = callback.best_model_path or callback.last_model_path
    return Path(best) if best else None


def _close_loggers(loggers: list) -> None:
    for logger in loggers:
        if type(logger).__name__ == "WandbLogger":
            import wandb

            wandb.finish()  # a multirun's next job must not reuse this run


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> None:
    output_dir(cfg)
    finish(cfg, train(cfg))


if __name__ == "__main__":
    main()
