"""Kinematic boxes of the scenes, as half extents and centre offsets (metres, y up)."""

from __future__ import annotations

import numpy as np


def shake_box_walls(width: float, depth: float, height: float, border: float) -> tuple[np.ndarray, np.ndarray]:
    """The 5 walls (floor, left, right, back, front) of FluidShake's open box.

    Returns half extents (5, 3) and wall centres (5, 3) relative to the box's floor centre at y = 0.
    """
    half_height = (height + border) / 2
    half_extents = np.array(
        [
            [width / 2, border / 2, depth / 2],
            [border / 2, half_height, depth / 2],
            [border / 2, half_height, depth / 2],
            [width / 2 + border, half_height, border / 2],
            [width / 2 + border, half_height, border / 2],
        ]
    )
    centres = np.array(
        [
            [0.0, border / 2, 0.0],
            [-(width + border) / 2, half_height, 0.0],
            [(width + border) / 2, half_height, 0.0],
            [0.0, half_height, -(depth + border) / 2],
            [0.0, half_height, (depth + border) / 2],
        ]
    )
    return half_extents, centres
