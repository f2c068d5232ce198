"""Stream series → the columns the replay sources need: tactile frames and robot samples.

The tactile columns pair `/takktile/calibrated` (zeroed counts) with the nearest `/takktile/raw`
frame; the robot columns put the pose and wrench at each velocity message's time (position and
wrench linearly, orientation by normalised quaternion interpolation) and, for
`--velocity-frame sensor`, rotate the twist into the base frame.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from recorder.bagimport.errors import BagReadError
from recorder.bagimport.rotations import interpolate_poses, rotvec_to_matrix
from recorder.bagimport.series import Series
from recorder.mpl115a2 import temperature_c

log = logging.getLogger(__name__)

I64 = npt.NDArray[np.int64]
F64 = npt.NDArray[np.float64]
VelocityFrame = Literal["base", "sensor"]
VELOCITY_FRAMES: tuple[VelocityFrame, ...] = ("base", "sensor")
UINT16_MAX = 65535


# -- tactile ---------------------------------------------------------------------------------
@dataclass
class TactileColumns:
    """The tactile frames to replay: zeroed counts always, raw counts where known."""

    stamp_ns: I64
    zeroed_counts: F64  # (n, k)
    temperature_c: F64  # (n, k), NaN without Tadc
    pressure_adc: I64 | None = None  # (n, k)
    temperature_adc: I64 | None = None
    has_raw: npt.NDArray[np.bool_] | None = None  # (n,) frames that carry raw counts
    tare_adc: tuple[int, ...] = ()
    notes: list[str] = field(default_factory=list)

    @property
    def width(self) -> int:
        return int(self.zeroed_counts.shape[1]) if self.zeroed_counts.ndim == 2 else 0

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def take(self, lo: int, hi: int) -> TactileColumns:
        """Frames lo..hi-1."""

        def cut(a: Any) -> Any:
            return None if a is None else a[lo:hi]

        return replace(
            self,
            stamp_ns=self.stamp_ns[lo:hi],
            zeroed_counts=self.zeroed_counts[lo:hi],
            temperature_c=self.temperature_c[lo:hi],
            pressure_adc=cut(self.pressure_adc),
            temperature_adc=cut(self.temperature_adc),
            has_raw=cut(self.has_raw),
        )


def tactile_columns(raw: Series | None, pressure: Series | None) -> TactileColumns:
    """Zeroed counts from the pressure stream (or raw minus the tare), raw counts paired by time."""
    if pressure is not None and pressure.temperature is None and (raw is None or raw.topic != pressure.topic):
        return _from_zeroed(pressure, raw)
    source = raw if raw is not None else pressure
    if source is None or len(source) == 0:
        raise BagReadError("the tactile topic holds no usable messages")
    return _from_raw(source)


def _counts(values: F64, what: str, notes: list[str]) -> I64:
    rounded = np.rint(values)
    bad = ~np.isfinite(rounded) | (rounded < 0) | (rounded > UINT16_MAX)
    if bad.any():
        notes.append(f"{int(bad.sum())} {what} values outside 0..65535 were clipped")
    counts: I64 = np.clip(np.nan_to_num(rounded), 0, UINT16_MAX).astype(np.int64)
    return counts


def _from_raw(raw: Series) -> TactileColumns:
    notes: list[str] = []
    padc = _counts(raw.values, "Padc", notes)
    tadc = _counts(raw.temperature, "Tadc", notes) if raw.temperature is not None else None
    tare = padc[0].copy()
    notes.append(
        f"zeroed counts = Padc minus the first frame's Padc {tare.tolist()} (takktile_ros zeroes at start-up)"
    )
    temp = temperature_c(tadc) if tadc is not None else np.full(padc.shape, np.nan)
    return TactileColumns(
        stamp_ns=raw.stamp_ns,
        zeroed_counts=(padc - tare).astype(np.float64),
        temperature_c=temp,
        pressure_adc=padc,
        temperature_adc=tadc,
        has_raw=np.ones(len(raw), dtype=bool) if tadc is not None else None,
        tare_adc=tuple(int(v) for v in tare),
        notes=notes,
    )


def _from_zeroed(pressure: Series, raw: Series | None) -> TactileColumns:
    n, k = pressure.values.shape if len(pressure) else (0, 0)
    if n == 0:
        raise BagReadError(f"topic {pressure.topic} holds no usable tactile messages")
    notes = [f"zeroed counts from {pressure.topic} (takktile_ros calibrated: Padc minus the tare, not kPa)"]
    columns = TactileColumns(
        stamp_ns=pressure.stamp_ns,
        zeroed_counts=pressure.values,
        temperature_c=np.full((n, k), np.nan),
        notes=notes,
    )
    if raw is None or len(raw) == 0 or raw.temperature is None:
        return columns
    if raw.values.shape[1] != k:
        notes.append(
            f"{raw.topic} has {raw.values.shape[1]} barometers, {pressure.topic} {k}: raw counts not used"
        )
        return columns
    index, matched = match_nearest(pressure.stamp_ns, raw.stamp_ns, _tolerance_ns(pressure.stamp_ns))
    padc = np.zeros((n, k), dtype=np.int64)
    tadc = np.zeros((n, k), dtype=np.int64)
    padc[matched] = _counts(raw.values[index[matched]], "Padc", notes)
    tadc[matched] = _counts(raw.temperature[index[matched]], "Tadc", notes)
    temp = columns.temperature_c
    temp[matched] = temperature_c(tadc[matched])
    if matched.any():
        tare = np.median(padc[matched] - pressure.values[matched], axis=0)
        columns.tare_adc = tuple(round(float(v)) for v in tare)
        notes.append(f"tare Padc {list(columns.tare_adc)} (median of raw minus calibrated)")
    if not matched.all():
        notes.append(
            f"{int((~matched).sum())} of {n} frames had no {raw.topic} message within "
            f"{_tolerance_ns(pressure.stamp_ns) / 1e6:.1f} ms: no raw counts for them"
        )
    columns.pressure_adc, columns.temperature_adc, columns.has_raw = padc, tadc, matched
    return columns


def _tolerance_ns(stamps: I64) -> int:
    """Half the median interval (at most 5 ms): raw and calibrated of one loop iteration."""
    if stamps.size < 2:
        return 5_000_000
    return int(min(5_000_000, max(1, int(np.median(np.diff(stamps))) // 2)))


def match_nearest(t: I64, candidates: I64, tolerance_ns: int) -> tuple[I64, npt.NDArray[np.bool_]]:
    """For each `t`, the index of the nearest candidate time and whether it is within tolerance.

    Each candidate pairs with at most one `t` (the closest); both arrays must be sorted.
    """
    if candidates.size == 0:
        return np.zeros(t.size, dtype=np.int64), np.zeros(t.size, dtype=bool)
    right = np.clip(np.searchsorted(candidates, t), 0, candidates.size - 1)
    left = np.clip(right - 1, 0, candidates.size - 1)
    use_left = np.abs(t - candidates[left]) <= np.abs(candidates[right] - t)
    index = np.where(use_left, left, right).astype(np.int64)
    distance = np.abs(candidates[index] - t)
    ok = distance <= tolerance_ns
    # one-to-one: where two frames chose the same candidate keep the closer one
    order = np.lexsort((distance, index))
    first = np.ones(order.size, dtype=bool)
    first[1:] = index[order][1:] != index[order][:-1]
    unique = np.zeros(t.size, dtype=bool)
    unique[order[first]] = True
    return index, ok & unique


# -- robot -----------------------------------------------------------------------------------
@dataclass
class RobotColumns:
    """One robot sample per velocity message."""

    receive_ns: I64
    sample_ns: I64
    tcp_pose: F64  # (m, 6)
    tcp_speed: F64
    tcp_force: F64
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.sample_ns.size)

    def between(self, lo_ns: int, hi_ns: int) -> RobotColumns:
        """Samples taken within [lo_ns, hi_ns]."""
        keep = (self.sample_ns >= lo_ns) & (self.sample_ns <= hi_ns)
        return replace(
            self,
            receive_ns=self.receive_ns[keep],
            sample_ns=self.sample_ns[keep],
            tcp_pose=self.tcp_pose[keep],
            tcp_speed=self.tcp_speed[keep],
            tcp_force=self.tcp_force[keep],
        )


def robot_columns(
    velocity: Series, pose: Series | None, wrench: Series | None, *, velocity_frame: VelocityFrame = "base"
) -> RobotColumns:
    """The robot state at each velocity message: its twist (in the base frame), pose and wrench."""
    t = velocity.stamp_ns
    m = t.size
    notes: list[str] = []
    if pose is not None and len(pose):
        tcp_pose = interpolate_poses(pose.stamp_ns, pose.values, t)
    else:
        tcp_pose = np.zeros((m, 6))
        notes.append("no pose topic: tcp_pose is zero (identity orientation at the base origin)")
    speed = velocity.values.copy()
    if velocity_frame == "sensor":
        rot = rotvec_to_matrix(tcp_pose[:, 3:])
        speed[:, :3] = np.einsum("nij,nj->ni", rot, speed[:, :3])
        speed[:, 3:] = np.einsum("nij,nj->ni", rot, speed[:, 3:])
        notes.append(
            "twist read as sensor-frame and rotated into the base frame by the TCP orientation"
            + ("" if pose is not None and len(pose) else " (identity: no pose)")
        )
    if wrench is not None and len(wrench):
        force = np.column_stack([np.interp(t, wrench.stamp_ns, wrench.values[:, j]) for j in range(6)])
    else:
        force = np.full((m, 6), np.nan)
        notes.append("no wrench topic: tcp_force is NaN")
    return RobotColumns(velocity.receive_ns, t, tcp_pose, speed, force, notes)
