"""Rollout files, format version 1: one HDF5 file per split, one group per rollout.

Layout (docs/format.md): root attributes `format_version`, `env`, `dt`, `generator`, `config`; groups
`rollouts/<i>` (i zero-padded to 5 digits, 0..R-1) with `positions` (T, N, 3) f32, optional
`rest_positions` (T, N, 3) f32 and `velocities` (T, N, 3) f32, `material` (N,) i8, `instance` (N,) i32,
`clusters` (N,) i32, and for scenes with kinematic boxes `shape_positions` (T, S, 3) f32,
`shape_quats` (T, S, 4) f32 (x, y, z, w), `shape_half_extents` (S, 3) f32; attributes `seed` and the
scene's sampled parameters.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from dpi.errors import RolloutFileError
from dpi.io.atomic import atomic_path
from dpi.materials import Material

FORMAT_VERSION = 1
ROLLOUT_GROUP = "rollouts"

# name -> (dtype, shape in symbols); T frames, N particles, S shapes.
FIELDS: dict[str, tuple[np.dtype, tuple[str | int, ...]]] = {
    "positions": (np.dtype(np.float32), ("T", "N", 3)),
    "rest_positions": (np.dtype(np.float32), ("T", "N", 3)),
    "velocities": (np.dtype(np.float32), ("T", "N", 3)),
    "material": (np.dtype(np.int8), ("N",)),
    "instance": (np.dtype(np.int32), ("N",)),
    "clusters": (np.dtype(np.int32), ("N",)),
    "shape_positions": (np.dtype(np.float32), ("T", "S", 3)),
    "shape_quats": (np.dtype(np.float32), ("T", "S", 4)),
    "shape_half_extents": (np.dtype(np.float32), ("S", 3)),
}
REQUIRED = ("positions", "material", "instance", "clusters")
SHAPE_FIELDS = ("shape_positions", "shape_quats", "shape_half_extents")
MATERIAL_CODES = tuple(int(m) for m in Material)


@dataclass
class Rollout:
    """One simulated episode. Arrays as in FIELDS; `attrs` holds `seed` and sampled scene parameters."""

    positions: np.ndarray
    material: np.ndarray
    instance: np.ndarray
    clusters: np.ndarray
    rest_positions: np.ndarray | None = None
    velocities: np.ndarray | None = None
    shape_positions: np.ndarray | None = None
    shape_quats: np.ndarray | None = None
    shape_half_extents: np.ndarray | None = None
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def num_particles(self) -> int:
        return self.positions.shape[1]

    @property
    def num_shapes(self) -> int:
        return 0 if self.shape_half_extents is None else self.shape_half_extents.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in FIELDS if getattr(self, name) is not None}

    def frames(self, name: str, start: int, stop: int) -> np.ndarray:
        """Frames start..stop-1 of a per-frame field. Shapes: -> (stop - start, ...)."""
        return getattr(self, name)[start:stop]

    def has(self, name: str) -> bool:
        return getattr(self, name, None) is not None

    def first_frames(self, count: int) -> Rollout:
        """This rollout cut to its first `count` frames (every per-frame field)."""
        per_frame = [name for name, (_, shape) in FIELDS.items() if shape[0] == "T" and self.has(name)]
        return replace(self, **{name: getattr(self, name)[:count] for name in per_frame})

    def particle_velocities(self, dt: float) -> np.ndarray:
        """(T, N, 3): stored velocities, else (p_t - p_{t-1}) / dt with v_0 = 0."""
        if self.velocities is not None:
            return self.velocities
        return derive_velocities(self.positions, dt)


def derive_velocities(positions: np.ndarray, dt: float) -> np.ndarray:
    """(T, ..., 3) -> (T, ..., 3): v_t = (p_t - p_{t-1}) / dt, v_0 = 0."""
    velocities = np.zeros_like(positions)
    velocities[1:] = (positions[1:] - positions[:-1]) / dt
    return velocities


def step_velocities(positions: np.ndarray, dt: float) -> np.ndarray:
    """(T, ..., 3) -> (T, ..., 3): u_t = (p_{t+1} - p_t) / dt, the motion over step t; u_{T-1} = u_{T-2}.

    A kinematic shape's motion over the step being predicted is the control input (where the
    fingers or the shaken box go next), so the model reads it rather than the past motion.
    """
    velocities = np.zeros_like(positions)
    if len(positions) > 1:
        velocities[:-1] = (positions[1:] - positions[:-1]) / dt
        velocities[-1] = velocities[-2]
    return velocities


def check_rollout(arrays: dict[str, np.ndarray], where: str) -> None:
    """Raise RolloutFileError naming `where` and the field if the arrays break the schema."""
    for name in REQUIRED:
        if name not in arrays:
            raise RolloutFileError(f"{where}: {name}: missing dataset")
    present = [name for name in SHAPE_FIELDS if name in arrays]
    if present and len(present) != len(SHAPE_FIELDS):
        missing = sorted(set(SHAPE_FIELDS) - set(present))
        raise RolloutFileError(f"{where}: {missing[0]}: missing dataset (the other shape fields are present)")
    sizes = {
        "T": arrays["positions"].shape[0] if arrays["positions"].ndim == 3 else None,
        "N": arrays["positions"].shape[1] if arrays["positions"].ndim == 3 else None,
        "S": arrays["shape_half_extents"].shape[0]
        if "shape_half_extents" in arrays and arrays["shape_half_extents"].ndim == 2
        else None,
    }
    for name, value in arrays.items():
        if name not in FIELDS:
            continue
        dtype, symbols = FIELDS[name]
        expected = tuple(sizes[s] if isinstance(s, str) else s for s in symbols)
        if value.dtype != dtype or value.shape != expected:
            dims = [f"{s}={sizes[s]}" if isinstance(s, str) else str(s) for s in symbols]
            want = f"({dims[0]},)" if len(dims) == 1 else "(" + ", ".join(dims) + ")"
            raise RolloutFileError(f"{where}: {name}: expected shape {want} {dtype}, got {value.shape} {value.dtype}")
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            bad = np.argwhere(~np.isfinite(value))[0]
            raise RolloutFileError(
                f"{where}: {name}: non-finite value {value[tuple(bad)]} at index {tuple(bad.tolist())}"
            )
    if sizes["T"] is not None and sizes["T"] < 2:
        raise RolloutFileError(f"{where}: positions: expected at least 2 frames, got {sizes['T']}")
    if not np.isin(arrays["material"], MATERIAL_CODES).all():
        raise RolloutFileError(
            f"{where}: material: expected codes 0 (fluid), 1 (rigid), 2 (plastic), "
            f"got {sorted(set(np.unique(arrays['material']).tolist()))}"
        )
    if (arrays["instance"] < 0).any():
        raise RolloutFileError(f"{where}: instance: expected object ids >= 0")
    if (arrays["clusters"] < -1).any():
        raise RolloutFileError(f"{where}: clusters: expected root ids >= 0, or -1 where there is no hierarchy")


def rollout_name(index: int) -> str:
    return f"{index:05d}"


class RolloutWriter:
    """Writes rollouts one at a time to a temporary file; `close()` renames it into place.

    An interrupted writer (exception or kill) leaves no file under the final name.
    """

    def __init__(self, path: str | os.PathLike, *, env: str, dt: float, generator: str, config: str = ""):
        self.path = Path(path)
        self._atomic = atomic_path(self.path)
        self._tmp = self._atomic.__enter__()
        self._file = h5py.File(self._tmp, "w")
        self._file.attrs.update(
            format_version=FORMAT_VERSION, env=env, dt=float(dt), generator=generator, config=config
        )
        self._group = self._file.create_group(ROLLOUT_GROUP)
        self.count = 0

    def add(self, rollout: Rollout) -> None:
        where = f"{self.path}: rollout {rollout_name(self.count)}"
        arrays = rollout.arrays()
        check_rollout(arrays, where)
        group = self._group.create_group(rollout_name(self.count))
        for name, value in arrays.items():
            group.create_dataset(name, data=value)
        for key, value in rollout.attrs.items():
            group.attrs[key] = value
        self.count += 1

    def close(self) -> None:
        self._file.close()
        self._atomic.__exit__(None, None, None)

    def abort(self) -> None:
        self._file.close()
        self._atomic.__exit__(RuntimeError, RuntimeError("aborted"), None)

    def __enter__(self) -> RolloutWriter:
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


def write_rollouts(
    path: str | os.PathLike, rollouts: Sequence[Rollout], *, env: str, dt: float, generator: str, config: str = ""
) -> None:
    with RolloutWriter(path, env=env, dt=dt, generator=generator, config=config) as writer:
        for rollout in rollouts:
            writer.add(rollout)


class RolloutFile:
    """Read access to one rollout file. Opening checks the header and the rollout ids;
    `validate()` checks every rollout's datasets; `rollout(i)` checks the one it reads."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        if not self.path.is_file():
            raise RolloutFileError(f"{self.path}: no such rollout file")
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as error:
            raise RolloutFileError(f"{self.path}: unreadable (truncated or not HDF5): {error}") from None
        self._datasets: dict[tuple[int, str], h5py.Dataset] = {}  # training reads frames by the thousand
        try:
            self._check_header()
        except Exception:
            self._file.close()
            raise

    def _check_header(self) -> None:
        attrs = self._file.attrs
        for key in ("format_version", "env", "dt"):
            if key not in attrs:
                raise RolloutFileError(f"{self.path}: attribute {key}: missing")
        if int(attrs["format_version"]) != FORMAT_VERSION:
            raise RolloutFileError(
                f"{self.path}: attribute format_version: expected {FORMAT_VERSION}, got {attrs['format_version']}"
            )
        if ROLLOUT_GROUP not in self._file:
            raise RolloutFileError(f"{self.path}: group {ROLLOUT_GROUP}: missing")
        names = list(self._file[ROLLOUT_GROUP].keys())
        if not names:
            raise RolloutFileError(f"{self.path}: group {ROLLOUT_GROUP}: holds no rollouts")
        for name in names:
            if not re.fullmatch(r"\d{5}", name):
                raise RolloutFileError(f"{self.path}: rollout {name!r}: expected a 5-digit rollout id")
        ids = sorted(int(n) for n in names)
        if ids != list(range(len(ids))):
            gap = next(i for i, rid in enumerate(ids) if rid != i)
            raise RolloutFileError(
                f"{self.path}: rollout {rollout_name(gap)}: missing (rollout ids must be 0..R-1 "
                f"without gaps; found {len(ids)} rollouts up to {rollout_name(ids[-1])})"
            )
        self.num_rollouts = len(ids)

    @property
    def env(self) -> str:
        return str(self._file.attrs["env"])

    @property
    def dt(self) -> float:
        return float(self._file.attrs["dt"])

    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self._file.attrs)

    def __len__(self) -> int:
        return self.num_rollouts

    def _group_of(self, index: int) -> h5py.Group:
        if not 0 <= index < self.num_rollouts:
            raise IndexError(f"{self.path}: rollout {index} out of range 0..{self.num_rollouts - 1}")
        return self._file[ROLLOUT_GROUP][rollout_name(index)]

    def rollout(self, index: int) -> Rollout:
        """Read and check rollout `index`."""
        group = self._group_of(index)
        where = f"{self.path}: rollout {rollout_name(index)}"
        arrays = {}
        for name in group.keys():
            try:
                arrays[name] = group[name][()]
            except (OSError, KeyError) as error:
                raise RolloutFileError(f"{where}: {name}: unreadable (truncated file?): {error}") from None
        check_rollout(arrays, where)
        known = {name: arrays[name] for name in FIELDS if name in arrays}
        return Rollout(**known, attrs=dict(group.attrs))

    def frames(self, index: int, name: str, start: int, stop: int) -> np.ndarray:
        """Frames start..stop-1 of a (T, ...) dataset, without reading the rest."""
        if (index, name) not in self._datasets:
            self._datasets[index, name] = self._group_of(index)[name]
        return self._datasets[index, name][start:stop]

    def rollout_attrs(self, index: int) -> dict[str, Any]:
        return dict(self._group_of(index).attrs)

    def has(self, index: int, name: str) -> bool:
        return name in self._group_of(index)

    def static(self, index: int, name: str) -> np.ndarray | None:
        group = self._group_of(index)
        return group[name][()] if name in group else None

    def num_frames(self, index: int) -> int:
        return self._group_of(index)["positions"].shape[0]

    def view(self, index: int) -> StoredRollout:
        """Rollout `index` read frame by frame, without loading the whole rollout."""
        return StoredRollout(self, index)

    def validate(self) -> None:
        for index in range(self.num_rollouts):
            self.rollout(index)

    def __iter__(self) -> Iterator[Rollout]:
        for index in range(self.num_rollouts):
            yield self.rollout(index)

    def close(self) -> None:
        self._datasets.clear()
        self._file.close()

    def __enter__(self) -> RolloutFile:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class StoredRollout:
    """One rollout of an open file, read on demand (the frame access of `Rollout`)."""

    def __init__(self, file: RolloutFile, index: int):
        self.file, self.index = file, index

    def frames(self, name: str, start: int, stop: int) -> np.ndarray:
        return self.file.frames(self.index, name, start, stop)

    def has(self, name: str) -> bool:
        return self.file.has(self.index, name)


def split_paths(data_dir: str | os.PathLike, env: str, split: str) -> list[Path]:
    """The files of a split: `<data_dir>/<env>/<split>.h5`, or all its shards `<split>-<k>-of-<n>.h5`."""
    folder = Path(data_dir) / env
    single = folder / f"{split}.h5"
    shards = sorted(folder.glob(f"{split}-*-of-*.h5"), key=lambda p: int(p.stem.split("-")[-3]))
    if single.exists() and shards:
        raise RolloutFileError(f"{folder}: both {single.name} and shards of split {split!r}; keep one")
    if single.exists():
        return [single]
    if not shards:
        raise RolloutFileError(f"{single}: no such rollout file (nor shards {split}-<k>-of-<n>.h5)")
    counts = {int(p.stem.split("-")[-1]) for p in shards}
    if len(counts) != 1 or len(shards) != counts.pop():
        raise RolloutFileError(f"{folder}: shards of split {split!r} are incomplete: {[p.name for p in shards]}")
    return shards


class RolloutSet:
    """All rollouts of a split over its files; rollout k of the set is (file, local index)."""

    def __init__(self, paths: Sequence[str | os.PathLike]):
        self.paths = [Path(p) for p in paths]
        self._files: list[RolloutFile] | None = None
        files = self.files
        self.index = [(f, i) for f, rf in enumerate(files) for i in range(len(rf))]
        envs = {rf.env for rf in files}
        if len(envs) != 1:
            raise RolloutFileError(f"{self.paths[0]}: shards disagree on env: {sorted(envs)}")
        self.env = envs.pop()
        self.dt = files[0].dt
        # h5py handles must not cross a fork: workers reopen lazily.
        self.close()

    @property
    def files(self) -> list[RolloutFile]:
        if self._files is None or self._pid != os.getpid():
            self._files = [RolloutFile(p) for p in self.paths]
            self._pid = os.getpid()
        return self._files

    def __len__(self) -> int:
        return len(self.index)

    def locate(self, rollout: int) -> tuple[RolloutFile, int]:
        f, i = self.index[rollout]
        return self.files[f], i

    def rollout(self, rollout: int) -> Rollout:
        rf, i = self.locate(rollout)
        return rf.rollout(i)

    def validate(self) -> None:
        for rf in self.files:
            rf.validate()

    def close(self) -> None:
        if self._files is not None:
            for rf in self._files:
                rf.close()
        self._files = None

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_files"] = None
        return state
