"""Config resolvers the conf/ files use (registered on importing dpi, before any config is composed)."""

from __future__ import annotations

import os

from omegaconf import OmegaConf


def parallel_jobs(threads: int, workers: int = 0) -> int:
    """How many jobs of `threads` torch threads and `workers` loader processes each this process's cores
    hold (at least one)."""
    return max(1, len(os.sched_getaffinity(0)) // max(1, int(threads) + int(workers)))


def run_tags() -> list[str]:
    """The command-line overrides of this Hydra job that say what it computes (a dashboard's tags: wandb
    takes up to 64 characters each)."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return []
    overrides = HydraConfig.get().overrides.task
    return [o[:64] for o in overrides if not o.startswith(("paths.", "hydra.", "logger"))]


# hydra/launcher=joblib sizes its pool with it (conf/hydra/launcher/joblib.yaml); logger=wandb tags runs
OmegaConf.register_new_resolver("dpi_jobs", parallel_jobs, replace=True)
OmegaConf.register_new_resolver("dpi_tags", run_tags, replace=True)
