"""Checkpoints shipped with the package, addressed as `ckpt=pretrained:<name>` by evaluate, render and
control (each `<name>.ckpt` beside this file), and the figures each was measured at (`checkpoints.json`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dpi.errors import UserError
from dpi.io.atomic import write_text_atomic

FOLDER = Path(__file__).resolve().parent
PREFIX = "pretrained:"
RECORDS = "checkpoints.json"


def names(folder: Path = FOLDER) -> list[str]:
    """The shipped checkpoints' names."""
    return sorted(path.stem for path in folder.glob("*.ckpt"))


def resolve(ckpt: str | Path, folder: Path = FOLDER) -> Path:
    """The file a `ckpt` setting names: `pretrained:<name>` is the shipped `<name>.ckpt`, anything else a path."""
    text = str(ckpt)
    if not text.startswith(PREFIX):
        return Path(text)
    name = text[len(PREFIX) :]
    path = folder / f"{name}.ckpt"
    if not path.is_file():
        shipped = ", ".join(f"{PREFIX}{n}" for n in names(folder)) or "none"
        raise UserError(f"ckpt={text}: no such shipped checkpoint; the package has: {shipped}")
    return path


def records(folder: Path = FOLDER) -> dict[str, dict[str, Any]]:
    """Per shipped name, the figures it was measured at (FleX and valid rollout MSE, steps, command, ...)."""
    path = folder / RECORDS
    return json.loads(path.read_text()) if path.is_file() else {}


def set_record(name: str, record: dict[str, Any], folder: Path = FOLDER) -> None:
    """Keep `record` as the figures of the shipped `name` in `checkpoints.json`."""
    table = {**records(folder), name: record}
    write_text_atomic(folder / RECORDS, json.dumps(table, indent=1, sort_keys=True) + "\n")
