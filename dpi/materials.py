"""Material codes, as stored in rollout files (`material` int8) and read by every layer."""

from __future__ import annotations

from enum import IntEnum


class Material(IntEnum):
    FLUID = 0
    RIGID = 1
    PLASTIC = 2

    @property
    def label(self) -> str:
        """The name in configs and metric keys: fluid, rigid, plastic."""
        return self.name.lower()


MATERIAL_NAMES = {m.label: m for m in Material}
