"""Augmentations of the 2x3 fingertip array for training code (numpy, pure).

Channel layout (docs/hardware.md §3): top row 5 4 3, bottom row 0 1 2; +x runs 0 -> 1 -> 2, +y from the
bottom row to the top. Each map gives, for every output channel, the input channel it takes, and
the sign changes of the velocity label [vx, vy, omega]:

- flip_x (mirror x -> -x, the prior code's v_flip): channels [2,1,0,5,4,3], vx and omega negated;
- flip_y (mirror y -> -y, the prior code's h_flip): channels [5,4,3,2,1,0], vy and omega negated;
- rotate_180 (both): channels [3,4,5,0,1,2], vx and vy negated, omega unchanged.

Pressure arrays have channels last (..., 6); velocity arrays have [vx, vy, omega] last (..., 3).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Final

import numpy as np
import numpy.typing as npt

from labeller.annotate import direction_class

Array = npt.NDArray[np.floating]

#: The 2x3 image of the six channels: rows top, bottom; columns x = 0, 1, 2.
IMAGE_LAYOUT: Final = ((5, 4, 3), (0, 1, 2))
CHANNEL_MAPS: Final[dict[str, tuple[int, ...]]] = {
    "flip_x": (2, 1, 0, 5, 4, 3),
    "flip_y": (5, 4, 3, 2, 1, 0),
    "rotate_180": (3, 4, 5, 0, 1, 2),
}
VELOCITY_SIGNS: Final[dict[str, tuple[float, float, float]]] = {
    "flip_x": (-1.0, 1.0, -1.0),
    "flip_y": (1.0, -1.0, -1.0),
    "rotate_180": (-1.0, -1.0, 1.0),
}


def _apply(name: str, pressure: Array, velocity: Array) -> tuple[Array, Array]:
    mapped: Array = pressure[..., list(CHANNEL_MAPS[name])]
    signs = np.asarray(VELOCITY_SIGNS[name], dtype=velocity.dtype)
    return mapped, velocity * signs


def flip_x(pressure: Array, velocity: Array) -> tuple[Array, Array]:
    """Mirror about the vertical axis (x -> -x)."""
    return _apply("flip_x", pressure, velocity)


def flip_y(pressure: Array, velocity: Array) -> tuple[Array, Array]:
    """Mirror about the horizontal axis (y -> -y)."""
    return _apply("flip_y", pressure, velocity)


def rotate_180(pressure: Array, velocity: Array) -> tuple[Array, Array]:
    """Rotate the array by 180 degrees (x -> -x and y -> -y)."""
    return _apply("rotate_180", pressure, velocity)


AUGMENTATIONS: Final[dict[str, Callable[[Array, Array], tuple[Array, Array]]]] = {
    "flip_x": flip_x,
    "flip_y": flip_y,
    "rotate_180": rotate_180,
}


def to_image(pressure: Array) -> Array:
    """(..., 6) channels -> (..., 2, 3) images laid out as IMAGE_LAYOUT."""
    out: Array = pressure[..., np.asarray(IMAGE_LAYOUT)]
    return out


def direction_class_map(name: str) -> npt.NDArray[np.int8]:
    """Lookup table old direction class (0..8) -> class after the augmentation `name`."""
    angles = (np.arange(8) * np.pi / 4) - np.pi  # class k centre: atan2 = (k - 1) * 45 deg - 180
    unit = np.stack([np.cos(angles), np.sin(angles), np.zeros(8)], axis=-1)
    signs = np.asarray(VELOCITY_SIGNS[name])
    moved = unit * signs
    table = np.zeros(9, dtype=np.int8)
    table[1:] = direction_class(moved[:, 0], moved[:, 1], 0.5)
    return table
