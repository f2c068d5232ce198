"""Augmentation maps: physically consistent channel permutations and velocity sign changes."""

from __future__ import annotations

import numpy as np
import pytest

from labeller.annotate import direction_class
from labeller.augment import (
    AUGMENTATIONS,
    CHANNEL_MAPS,
    direction_class_map,
    flip_x,
    flip_y,
    rotate_180,
    to_image,
)

# Taxel centres (x right 0..2, y up 0..1) of channels 0..5: bottom row 0 1 2, top row 5 4 3.
POSITIONS = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [1, 1], [0, 1]], dtype=float)
MIRRORS = {
    "flip_x": lambda p: np.stack([2 - p[:, 0], p[:, 1]], axis=1),
    "flip_y": lambda p: np.stack([p[:, 0], 1 - p[:, 1]], axis=1),
    "rotate_180": lambda p: np.stack([2 - p[:, 0], 1 - p[:, 1]], axis=1),
}


def _field(positions: np.ndarray) -> np.ndarray:
    # An asymmetric pressure pattern, so any wrong permutation shows.
    x, y = positions[:, 0], positions[:, 1]
    return np.asarray(10 * x**2 + 3 * y + x * y, dtype=np.float64)


@pytest.mark.parametrize("name", sorted(AUGMENTATIONS))
def test_channel_maps_mirror_the_taxel_geometry(name: str) -> None:
    pressure = _field(POSITIONS)[None, None, :]  # (1, 1, 6)
    augmented, _ = AUGMENTATIONS[name](pressure, np.zeros((1, 3)))
    # The augmented array at a taxel shows what the original showed at its mirror image.
    np.testing.assert_allclose(augmented[0, 0], _field(MIRRORS[name](POSITIONS)))


def test_maps_and_signs_match_the_prior_code() -> None:
    assert CHANNEL_MAPS == {
        "flip_x": (2, 1, 0, 5, 4, 3),
        "flip_y": (5, 4, 3, 2, 1, 0),
        "rotate_180": (3, 4, 5, 0, 1, 2),
    }
    v = np.array([[0.01, 0.02, 0.3]])
    assert flip_x(np.zeros((1, 6)), v)[1].tolist() == [[-0.01, 0.02, -0.3]]
    assert flip_y(np.zeros((1, 6)), v)[1].tolist() == [[0.01, -0.02, -0.3]]
    assert rotate_180(np.zeros((1, 6)), v)[1].tolist() == [[-0.01, -0.02, 0.3]]


@pytest.mark.parametrize("name", sorted(AUGMENTATIONS))
def test_each_augmentation_is_an_involution(name: str) -> None:
    rng = np.random.default_rng(0)
    pressure, velocity = rng.normal(size=(4, 100, 6)), rng.normal(size=(4, 3))
    twice = AUGMENTATIONS[name](*AUGMENTATIONS[name](pressure, velocity))
    np.testing.assert_array_equal(twice[0], pressure)
    np.testing.assert_array_equal(twice[1], velocity)


def test_rotation_is_both_flips() -> None:
    rng = np.random.default_rng(1)
    pressure, velocity = rng.normal(size=(3, 6)), rng.normal(size=(3, 3))
    both = flip_x(*flip_y(pressure, velocity))
    rotated = rotate_180(pressure, velocity)
    np.testing.assert_array_equal(both[0], rotated[0])
    np.testing.assert_array_equal(both[1], rotated[1])


def test_image_layout() -> None:
    image = to_image(np.arange(6.0))
    assert image.tolist() == [[5.0, 4.0, 3.0], [0.0, 1.0, 2.0]]


@pytest.mark.parametrize("name", sorted(AUGMENTATIONS))
def test_direction_class_map_follows_the_velocity(name: str) -> None:
    table = direction_class_map(name)
    angles = np.radians(np.arange(8) * 45.0 - 180.0)
    velocity = np.stack([np.cos(angles), np.sin(angles), np.zeros(8)], axis=1) * 0.01
    classes = direction_class(velocity[:, 0], velocity[:, 1], 0.003)
    _, moved = AUGMENTATIONS[name](np.zeros((8, 6)), velocity)
    moved64 = np.asarray(moved, dtype=np.float64)
    assert table[classes].tolist() == direction_class(moved64[:, 0], moved64[:, 1], 0.003).tolist()
    assert table[0] == 0
