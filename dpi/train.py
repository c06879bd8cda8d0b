"""python -m dpi.train env=<env> [model=<model>] [...]: fit, checkpoint, roll out the valid split.

Creates the env's rollout files first when there are none (see `ensure_data`). Where the FleX reference
rollouts of the env are present (`reference_dir`), also rolls them out (`flex/...` metrics).
Prints the metrics JSON (also in <run dir>/metrics.json) as its last line.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import hydra
import lightning.pytorch as pl
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from hydra.utils import instantiate
from lightning.pytorch.callbacks import LearningRateMonitor, OnExceptionCheckpoint
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig, OmegaConf

from dpi.configs import CONF_DIR
from dpi.entry import finish, output_dir, setup_process
from dpi.errors import NotApplicable, UserError, exit_on_user_error
from dpi.evaluation import evaluate_split, flex_dir, load_rollouts
from dpi.io.flex import rollout_dirs, run_import
from dpi.io.rollouts import RolloutSet, split_paths
from dpi.io.stats import load_or_compute_stats
from dpi.scene import Scene
from dpi.sim.generation import generate
from dpi.sim.scenes import shape_extents_of
from dpi.simulator import LearnedSimulator
from tasks.divergence import DivergenceStop
from tasks.selection import StableCheckpoint

GENERATE_CONFIG = CONF_DIR / "generate.yaml"


def _children(group: DictConfig | None) -> list:
    """Instantiate the named children of a logger or callbacks group (a null child is switched off)."""
    return [instantiate(child) for child in (group or {}).values() if child is not None]


def ensure_data(cfg: DictConfig) -> None:
    """Create the env's rollout files when there are none: simulated, or imported from FleX."""
    folder = Path(str(cfg.paths.data_dir)) / cfg.env.name
    if any(folder.glob("train*.h5")) or any(folder.glob("valid*.h5")):
        return
    if _in_sweep():  # parallel jobs must not write the files the others read
        valid = cfg.get("bootstrap_valid_rollouts")
        raise UserError(
            f"paths.data_dir: no rollout files in {folder}; a sweep reads data made beforehand: "
            f"python -m dpi.generate env={cfg.env.name} generate.n_rollouts={cfg.bootstrap_rollouts} "
            + ("" if valid is None else f"generate.valid_rollouts={valid} ")
            + f"paths.data_dir={cfg.paths.data_dir}"
        )
    if cfg.bootstrap == "simulate":
        print(f"no rollout files in {folder}: simulating {cfg.bootstrap_rollouts} rollouts", flush=True)
        settings = OmegaConf.load(GENERATE_CONFIG).generate  # the generator's own defaults
        settings.n_rollouts = int(cfg.bootstrap_rollouts)
        settings.valid_rollouts = cfg.get("bootstrap_valid_rollouts")
        generate(
            OmegaConf.create(
                {
                    "env": OmegaConf.to_container(cfg.env, resolve=True),
                    "seed": int(cfg.seed),
                    "paths": {"data_dir": str(cfg.paths.data_dir)},
                    "generate": settings,
                }
            )
        )
        return
    if cfg.bootstrap != "reference":
        raise UserError(f"bootstrap: expected simulate or reference, got {cfg.bootstrap!r}")
    source = flex_dir(str(cfg.reference_dir), cfg.env)
    if not (source / "valid").is_dir():
        raise UserError(f"reference_dir: no FleX rollouts at {source}")
    count = len(rollout_dirs(source / "valid"))
    if count < 2:
        raise UserError(f"{source}/valid: {count} rollout; a train and a valid split need 2")
    regroup = {
        "train": {"from": "valid", "rollouts": list(range(count - 1))},
        "valid": {"from": "valid", "rollouts": [count - 1]},
    }
    print(f"no rollout files in {folder}: importing the reference FleX rollouts from {source}", flush=True)
    run_import(
        OmegaConf.create(
            {
                "env": OmegaConf.to_container(cfg.env, resolve=True),
                "src": str(source),
                "out": str(cfg.paths.data_dir),
                "splits": [],
                "regroup": regroup,
            }
        ),
        shape_extents_of(cfg.env.name),
    )


def check_valid_rollouts(cfg: DictConfig, env_name: str) -> None:
    """A search's objective is the valid rollout error: over too few rollouts it picks by luck."""
    least = int(cfg.get("search_valid_rollouts") or 0)
    if least == 0:
        return
    folder = Path(str(cfg.paths.data_dir)) / env_name
    count = len(RolloutSet(split_paths(cfg.paths.data_dir, env_name, "valid")))
    if count < least:
        total = max(int(cfg.bootstrap_rollouts), least + 1)
        raise UserError(
            f"search_valid_rollouts: the search's objective needs at least {least} valid rollouts; {folder} has "
            f"{count}: python -m dpi.generate env={env_name} generate.n_rollouts={total} "
            f"generate.valid_rollouts={least} paths.data_dir={cfg.paths.data_dir}"
        )


def objective(cfg: DictConfig, result: dict) -> float | None:
    """The value of `optimized_metric` that a sweeper minimises (None where no metric is asked for)."""
    metric = cfg.get("optimized_metric")
    if metric is None or "skipped" in result:
        return None
    if metric not in result:
        raise UserError(f"optimized_metric: {metric!r} is not a metric of the run; it has {', '.join(sorted(result))}")
    value = result[metric]
    return float("nan") if value is None else float(value)


def _in_sweep() -> bool:
    """Whether this process runs one job of a Hydra multirun."""
    return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN


def train(cfg: DictConfig) -> dict | None:
    env, model = OmegaConf.to_container(cfg.env, resolve=True), OmegaConf.to_container(cfg.model, resolve=True)
    scene = Scene.for_model(env, model)  # the one scene of this run: datamodule, model and rollouts share it
    pl.seed_everything(int(cfg.seed), workers=True)
    setup_process(int(cfg.threads))
    ensure_data(cfg)
    check_valid_rollouts(cfg, scene.name)
    stats = load_or_compute_stats(RolloutSet(split_paths(cfg.paths.data_dir, scene.name, "train")))
    task = instantiate(cfg.task)(env=env, model=model, stats=stats, scene=scene)
    datamodule = instantiate(cfg.datamodule, _partial_=True)(scene=scene, graph_settings=task.model.graph_settings)
    datamodule.setup("fit")
    loggers = _children(cfg.get("logger"))
    callbacks = _children(cfg.get("callbacks"))
    if not loggers:  # logger=none: nothing to log the learning rate to
        callbacks = [c for c in callbacks if not isinstance(c, LearningRateMonitor)]
    for logger in loggers:  # the whole config beside the task's own hyperparameters
        logger.log_hyperparams({"config": OmegaConf.to_container(cfg, resolve=True)})
    trainer = instantiate(cfg.trainer, logger=loggers or False, callbacks=callbacks)
    started = time.perf_counter()
    learns = any(p.requires_grad for p in task.parameters())
    if learns:
        _fit(trainer, task, datamodule, cfg.get("ckpt_path"))
    seconds = time.perf_counter() - started
    if not trainer.is_global_zero:  # DDP: one process evaluates and writes the metrics
        return None
    checkpoint = _best_checkpoint(trainer) if learns else None
    if checkpoint is not None:
        task = type(task).load_from_checkpoint(checkpoint, map_location="cpu")
    simulator = LearnedSimulator(task.model, datamodule.builder)
    result = evaluate_split(simulator, datamodule.rollouts["valid"], max_rollouts=cfg.get("eval_rollouts"))
    result.update(_flex_metrics(cfg, simulator))
    result.update(
        env=scene.name,
        model=cfg.model.name,
        train_seconds=round(seconds, 1),
        train_steps=int(trainer.global_step),
        checkpoint=None if checkpoint is None else str(checkpoint),
        checkpoint_stable=_checkpoint_stable(trainer) if learns else None,
        diverged_at_step=_diverged_at(trainer),
        parameters=sum(p.numel() for p in task.parameters()),
    )
    _close_loggers(loggers)
    return result


def _fit(trainer: pl.Trainer, task: pl.LightningModule, datamodule, ckpt_path: str | None) -> None:
    """trainer.fit, resumed from `ckpt_path` (optimiser, schedule, step and random state) when given."""
    if ckpt_path is not None and not Path(str(ckpt_path)).is_file():
        raise UserError(f"ckpt_path: no checkpoint file at {ckpt_path}")
    try:
        trainer.fit(task, datamodule=datamodule, ckpt_path=None if ckpt_path is None else str(ckpt_path))
    except SIGTERMException:
        saved = [c.ckpt_path for c in trainer.callbacks if isinstance(c, OnExceptionCheckpoint)]
        where = f"; resume with ckpt_path={saved[0]}" if saved else " (callbacks.interrupted is off: nothing saved)"
        print(f"stopped by SIGTERM at step {trainer.global_step}{where}", flush=True)
        raise SystemExit(128 + signal.SIGTERM) from None


def _flex_metrics(cfg: DictConfig, simulator: LearnedSimulator) -> dict:
    """Rollout metrics on the FleX reference rollouts of the env (`flex/<metric>`), where they are present."""
    source = flex_dir(str(cfg.reference_dir), cfg.env)
    if not cfg.get("flex_eval", True) or not (source / "valid").is_dir():
        return {}
    print(f"rolling out the FleX reference rollouts in {source}", flush=True)
    result = evaluate_split(simulator, load_rollouts(cfg.env, source, "valid"))
    return {
        f"flex/{key}": result[key] for key in ("rollouts", "rollout_mse", "rollout_mse_std", "rollout_mse_per_rollout")
    }


def _best_checkpoint(trainer: pl.Trainer) -> Path | None:
    """best.ckpt; where nothing scored (no `select_on` value yet), the latest checkpoint."""
    paths = [c.best_model_path for c in trainer.callbacks if getattr(c, "best_model_path", "")]
    return Path(paths[0]) if paths else None


def _diverged_at(trainer: pl.Trainer) -> int | None:
    """The step at which DivergenceStop ended the run, or None."""
    return next((c.diverged_at for c in trainer.callbacks if isinstance(c, DivergenceStop)), None)


def _checkpoint_stable(trainer: pl.Trainer) -> bool | None:
    """Whether best.ckpt's neighbouring validations stayed close (tasks.selection), where that is judged."""
    judged = [c.stable_found for c in trainer.callbacks if isinstance(c, StableCheckpoint)]
    return judged[0] if judged else None


def _close_loggers(loggers: list) -> None:
    for logger in loggers:
        if type(logger).__name__ == "WandbLogger":
            import wandb

            wandb.finish()  # a multirun's next job must not reuse this run


@hydra.main(config_path="pkg://dpi.conf", config_name="train", version_base="1.3")
@exit_on_user_error
def main(cfg: DictConfig) -> float | None:
    output_dir(cfg)
    try:
        result = train(cfg)
    except NotApplicable as error:
        if not _in_sweep():
            raise
        # a sweep's grid may hold a model that does not fit a scene: recorded, the other jobs go on
        print(f"skipped: {error}", flush=True)
        result = {"env": cfg.env.name, "model": cfg.model.name, "skipped": str(error)}
    if result is None:
        return None
    finish(cfg, result)
    return objective(cfg, result)


if __name__ == "__main__":
    main()
