"""The scene description of an env config, checked once, read by the graph builder and the model.

Nothing in the code is special-cased by env name: what a scene has (materials, hierarchies, shapes,
boundary faces) is all here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from dpi.errors import ConfigError
from dpi.materials import MATERIAL_NAMES, Material

# Model config keys that shape the scene (its roots) rather than the network.
SCENE_KEYS = ("roots", "hierarchy", "hierarchy_all")


@dataclass(frozen=True)
class SceneObject:
    name: str
    material: Material
    hierarchy: bool


@dataclass(frozen=True)
class Scene:
    """What an env is made of. Distances in metres, time in seconds.

    `boundary_lower[d]` / `boundary_upper[d]` is the static container face on axis d, or None if open;
    `container`: the kinematic shapes are the walls of a box that holds the particles (FluidShake's).
    """

    name: str
    dt: float
    frames: int
    neighbor_radius: float
    history: int
    roots: int
    objects: tuple[SceneObject, ...]
    shapes: tuple[str, ...]
    contact_radius: float
    boundary_lower: tuple[float | None, float | None, float | None]
    boundary_upper: tuple[float | None, float | None, float | None]
    physical_params: tuple[tuple[str, float, float], ...] = ()  # (name, low, high), per rollout
    container: bool = False

    @property
    def materials(self) -> frozenset[Material]:
        return frozenset(obj.material for obj in self.objects)

    @property
    def has_plastic(self) -> bool:
        return Material.PLASTIC in self.materials

    @property
    def num_shapes(self) -> int:
        return len(self.shapes)

    @classmethod
    def from_config(cls, env: Mapping[str, Any]) -> Scene:
        """Check an env config (a dict or DictConfig) and build the scene; errors name the key."""
        objects = tuple(_scene_object(i, obj) for i, obj in enumerate(_get(env, "objects", Sequence)))
        if not objects:
            raise ConfigError("env.objects: expected at least one object")
        shapes = tuple(str(s) for s in _get(env, "shapes", Sequence))
        boundary = _get(env, "boundary", Mapping)
        scene = cls(
            name=str(_get(env, "name", str)),
            dt=_positive(env, "dt"),
            frames=int(_positive(env, "frames")),
            neighbor_radius=_positive(env, "neighbor_radius"),
            history=int(_non_negative(env, "history")),
            roots=int(_non_negative(env, "roots")),
            objects=objects,
            shapes=shapes,
            contact_radius=float(_non_negative(env, "contact_radius")),
            boundary_lower=_faces(boundary, "lower"),
            boundary_upper=_faces(boundary, "upper"),
            physical_params=_params(env.get("physical_params") or {}),
            container=bool(env.get("container", False)),
        )
        if scene.shapes and scene.contact_radius <= 0:
            raise ConfigError("env.contact_radius: expected > 0 when env.shapes is not empty")
        return scene

    @classmethod
    def for_model(cls, env: Mapping[str, Any], model: Mapping[str, Any]) -> Scene:
        """The scene a model sees: the env with the model's hierarchy settings (`SCENE_KEYS` of its config)."""
        return cls.from_config(env).with_hierarchy(
            int(model.get("roots", 0)), bool(model.get("hierarchy", True)), bool(model.get("hierarchy_all", False))
        )

    def with_hierarchy(self, roots: int, hierarchy: bool = True, every_object: bool = False) -> Scene:
        """The same scene with `roots` roots per hierarchical object (every object if `every_object`),
        or none if `hierarchy` is off."""
        if roots < 0:
            raise ConfigError(f"model.roots: expected >= 0, got {roots}")
        objects = tuple(
            SceneObject(o.name, o.material, (o.hierarchy or every_object) and hierarchy and roots > 0)
            for o in self.objects
        )
        return Scene(**{**self.__dict__, "roots": roots, "objects": objects})


def _get(env: Mapping[str, Any], key: str, kind: type) -> Any:
    if key not in env:
        raise ConfigError(f"env.{key}: missing")
    value = env[key]
    if kind is Sequence and (isinstance(value, (str, bytes)) or not _is_sequence(value)):
        raise ConfigError(f"env.{key}: expected a list, got {value!r}")
    if kind is Mapping and not hasattr(value, "keys"):
        raise ConfigError(f"env.{key}: expected a mapping, got {value!r}")
    return value


def _is_sequence(value: Any) -> bool:
    return hasattr(value, "__len__") and hasattr(value, "__getitem__") and not hasattr(value, "keys")


def _number(env: Mapping[str, Any], key: str) -> float:
    value = _get(env, key, float)
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"env.{key}: expected a number, got {value!r}") from None


def _positive(env: Mapping[str, Any], key: str) -> float:
    value = _number(env, key)
    if not value > 0:
        raise ConfigError(f"env.{key}: expected > 0, got {value}")
    return value


def _non_negative(env: Mapping[str, Any], key: str) -> float:
    value = _number(env, key)
    if not value >= 0:
        raise ConfigError(f"env.{key}: expected >= 0, got {value}")
    return value


def _scene_object(index: int, obj: Mapping[str, Any]) -> SceneObject:
    where = f"env.objects[{index}]"
    material = str(obj.get("material"))
    if material not in MATERIAL_NAMES:
        raise ConfigError(f"{where}.material: expected one of {', '.join(MATERIAL_NAMES)}, got {material!r}")
    return SceneObject(str(obj.get("name", index)), MATERIAL_NAMES[material], bool(obj.get("hierarchy", False)))


def _faces(boundary: Mapping[str, Any], side: str) -> tuple[float | None, float | None, float | None]:
    faces = boundary.get(side)
    if faces is None or not _is_sequence(faces) or len(faces) != 3:
        raise ConfigError(f"env.boundary.{side}: expected 3 entries (a number or null per axis), got {faces!r}")
    try:
        return tuple(None if f is None else float(f) for f in faces)  # type: ignore[return-value]
    except (TypeError, ValueError):
        raise ConfigError(f"env.boundary.{side}: expected numbers or null, got {list(faces)!r}") from None


def _params(params: Mapping[str, Any]) -> tuple[tuple[str, float, float], ...]:
    out = []
    for name, bounds in params.items():
        try:
            low, high = (float(b) for b in bounds)
        except (TypeError, ValueError):
            raise ConfigError(f"env.physical_params.{name}: expected [low, high], got {bounds!r}") from None
        if not high > low:
            raise ConfigError(f"env.physical_params.{name}: expected low < high, got [{low}, {high}]")
        out.append((str(name), low, high))
    return tuple(out)
