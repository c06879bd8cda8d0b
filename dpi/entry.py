"""What every entry point shares: its run dir, and the JSON line it prints last."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from dpi.io.atomic import write_text_atomic


def output_dir(cfg: DictConfig) -> Path:
    """The Hydra run dir (tests point `paths.output_dir` at a temp dir instead)."""
    path = Path(str(cfg.paths.output_dir))
    path.mkdir(parents=True, exist_ok=True)
    return path


def finish(cfg: DictConfig, result: dict[str, Any]) -> dict[str, Any]:
    """Write `metrics.json` into the run dir and print the same object as the last stdout line."""
    text = json.dumps(result, sort_keys=True)
    write_text_atomic(output_dir(cfg) / "metrics.json", text + "\n")
    print(text, flush=True)
    return result
