"""What every entry point shares: its process set up for torch on a CPU, its run dir, and the JSON
line it prints last."""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import math
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from dpi.io.atomic import write_text_atomic

# glibc's mallopt parameters
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3


def setup_process(threads: int) -> None:
    """Torch's CPU thread count, and freed memory kept for reuse (`keep_freed_memory`)."""
    torch.set_num_threads(threads)
    keep_freed_memory()


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed memory in the process instead of giving it back to the kernel.

    Each training or rollout step allocates and frees the same per-relation tensors (megabytes each).
    By default glibc maps those apart and unmaps them when freed, so every step faults their pages in
    again: 1-2.5 thousand page faults and 3-5 ms of system time per FluidFall training step of about
    55 ms (docs/speed.md). Returns whether it applied (not on a C library other than glibc)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    # every allocation on the heap (older glibc versions cap the threshold at 32 MiB)
    mapped = mallopt(M_MMAP_THRESHOLD, 1 << 30) or mallopt(M_MMAP_THRESHOLD, 32 << 20)
    return bool(mapped and mallopt(M_TRIM_THRESHOLD, 2**31 - 1))  # and the heap's free top kept


def output_dir(cfg: DictConfig) -> Path:
    """The Hydra run dir (tests point `paths.output_dir` at a temp dir instead)."""
    path = Path(str(cfg.paths.output_dir))
    path.mkdir(parents=True, exist_ok=True)
    return path


def json_safe(value: Any) -> Any:
    """`value` with every infinite or NaN float as None (JSON null), which every JSON parser reads."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(item) for item in value]
    return value


def finish(cfg: DictConfig, result: dict[str, Any]) -> dict[str, Any]:
    """Write `metrics.json` into the run dir and print the same object as the last stdout line.

    A metric that is not finite (a diverged rollout) is written as null (docs/hard_cases.md)."""
    text = json.dumps(json_safe(result), sort_keys=True, allow_nan=False)
    write_text_atomic(output_dir(cfg) / "metrics.json", text + "\n")
    print(text, flush=True)
    return result
