"""Checkpoints shipped with the package, addressed as `ckpt=pretrained:<name>` by evaluate, render and
control (each `<name>.ckpt` beside this file)."""

from __future__ import annotations

from pathlib import Path

from dpi.errors import UserError

FOLDER = Path(__file__).resolve().parent
PREFIX = "pretrained:"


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
