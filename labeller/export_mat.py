"""The thesis training code's per-trial `data.mat` files and directory tree (docs/hardware.md §4).

    mat/<train|val|validation>/takktile_<object>/<maneuver>/<speed>/takktile_<trial_id>/data.mat

The thesis layout has train/ and val/, its val being the test set: our test split goes to val/, our
train split to train/, and our validation split to validation/ (which the thesis loader ignores).
Objects: planar -> the material name, sphere -> sphere, cylinder-x -> horizontal, cylinder-y ->
vertical. Maneuvers asterisk and pendulum are filed as translation and rotation.

Fields (one row per kept window of the trial): num (N), mode ("servo"), material, time (N, 1)
seconds of each window's last sample since the trial's first sample, pressure float32 (N, W, 6)
zeroed counts, temp (N, 6) degrees C of the last sample, slip (N, 3) [vx, vy, omega] of the last
sample in m/s, m/s, rad/s, sensor frame. The header text is fixed so the bytes are reproducible.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import numpy.typing as npt
import scipy.io

from labeller.annotate import TrialConditions

MAT_SPLIT_DIRS = {"train": "train", "val": "validation", "test": "val"}
_OBJECTS = {"sphere": "sphere", "cylinder-x": "horizontal", "cylinder-y": "vertical"}
_MANEUVERS = {"asterisk": "translation", "pendulum": "rotation"}
_HEADER_BYTES = 116  # MAT 5 descriptive text, followed by subsystem offset, version, endianness


def mat_object(conditions: TrialConditions) -> str:
    """The object keyword of the thesis layout."""
    return _OBJECTS.get(conditions.curvature, conditions.material)


def mat_dir(root: Path, split: str, conditions: TrialConditions) -> Path:
    """The directory holding a trial's data.mat."""
    return (
        root
        / "mat"
        / MAT_SPLIT_DIRS[split]
        / f"takktile_{mat_object(conditions)}"
        / _MANEUVERS.get(conditions.maneuver, conditions.maneuver)
        / conditions.speed_bin
        / f"takktile_{conditions.trial_id}"
    )


def mat_bytes(fields: dict[str, object], header: str) -> bytes:
    """A MAT 5 file with a fixed header text (scipy writes the current date there)."""
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, fields, do_compression=True, oned_as="column")
    data = bytearray(buffer.getvalue())
    text = header.encode("ascii")[:_HEADER_BYTES].ljust(_HEADER_BYTES, b" ")
    data[:_HEADER_BYTES] = text
    return bytes(data)


def write_data_mat(
    path: Path,
    *,
    material: str,
    time_s: npt.NDArray[np.float64],
    pressure: npt.NDArray[np.float32],
    temperature_c: npt.NDArray[np.float64],
    slip: npt.NDArray[np.float64],
    header: str,
) -> None:
    """Write one data.mat (N = len(time_s) windows)."""
    n = time_s.shape[0]
    if pressure.shape[0] != n or temperature_c.shape != (n, 6) or slip.shape != (n, 3):
        raise ValueError("data.mat fields disagree on the number of windows")
    fields: dict[str, object] = {
        "num": np.array([[n]], dtype=np.float64),
        "mode": "servo",
        "material": material,
        "temp": temperature_c.astype(np.float64),
        "pressure": pressure.astype(np.float32),
        "time": time_s.astype(np.float64),
        "slip": slip.astype(np.float64),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(mat_bytes(fields, header))
