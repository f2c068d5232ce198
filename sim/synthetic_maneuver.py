"""A whole scripted maneuver with its /maneuver/state (a `sim.synthetic` script), for the viewer.

The simulator's conventions (TCP pointing down, rotation vector (pi, 0, 0), sensor frame = TCP
frame, so sensor +x = base +x, sensor +y = base -y, ω about the sensor normal = -ω about base z):
approach, settle, static, a slide along +x, static, a slide back, static, a rotation, retract.
Every sample has one /sync/sample and one /maneuver/state. The same field arrays give the trial
file (`write_trial`) and the live view's messages (`messages`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from schemas.metadata import RigInfo, SoftwareInfo, TrialInfo
from schemas.types import message_class
from schemas.vocabulary import standard_radius_m
from sim.synthetic import PERIOD_NS, STATE_TYPE, SYNC_TYPE, Fields, Metadata, Streams, write_streams

STATE_LEAD_NS = 500_000  # each maneuver state precedes its sample
START_NS = 1_000_000  # the first sample's stamp in a trial file
SURFACE_TOP_M = (0.40, -0.30, 0.200)
F64 = npt.NDArray[np.float64]

#: (phase code, samples, sensor vx m/s, ω about the normal rad/s, in contact, stroke)
SCRIPT: tuple[tuple[int, int, float, float, bool, int], ...] = (
    (1, 100, 0.0, 0.0, False, -1),   # approach
    (2, 50, 0.0, 0.0, True, -1),     # settle
    (3, 100, 0.0, 0.0, True, -1),    # static
    (4, 200, 0.05, 0.0, True, 0),    # slide +x
    (3, 100, 0.0, 0.0, True, -1),
    (4, 200, -0.05, 0.0, True, 1),   # slide back
    (3, 50, 0.0, 0.0, True, -1),
    (5, 150, 0.0, 1.0, True, 2),     # rotate
    (6, 50, 0.0, 0.0, False, -1),    # retract
)  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class Script:
    """Per-sample arrays of the scripted maneuver, repeated `repeats` times."""

    phase: npt.NDArray[np.uint8]
    stroke: npt.NDArray[np.int32]
    vx_mps: F64
    omega_radps: F64
    contact: npt.NDArray[np.bool_]

    @property
    def samples(self) -> int:
        return int(self.phase.shape[0])

    @property
    def slip(self) -> npt.NDArray[np.bool_]:
        """The expected slip label of samples in contact."""
        out: npt.NDArray[np.bool_] = (np.abs(self.vx_mps) > 0.003) | (np.abs(self.omega_radps) > 0.2)
        return out


def script(repeats: int = 1) -> Script:
    """The maneuver of SCRIPT, `repeats` times over."""
    parts = [(np.full(n, code), np.full(n, stroke), np.full(n, vx), np.full(n, w), np.full(n, touch))
             for code, n, vx, w, touch, stroke in SCRIPT] * repeats  # fmt: skip
    phase, stroke, vx, omega, contact = (np.concatenate(c) for c in zip(*parts, strict=True))
    return Script(
        phase=phase.astype(np.uint8), stroke=stroke.astype(np.int32), vx_mps=vx.astype(np.float64),
        omega_radps=omega.astype(np.float64), contact=contact.astype(np.bool_),
    )  # fmt: skip


def fields(s: Script, start_ns: int, force_n: float = 5.0, seed: int = 0) -> tuple[Fields, Fields]:
    """The /sync/sample and /maneuver/state fields of every sample, the first stamped `start_ns`."""
    n = s.samples
    rng = np.random.default_rng(seed)
    stamp = start_ns + np.arange(n, dtype=np.int64) * PERIOD_NS
    seq = np.arange(n, dtype=np.uint64)
    force = np.where(s.contact, force_n, 0.0)
    pose = np.zeros((n, 6))
    pose[:, 0] = SURFACE_TOP_M[0] + np.cumsum(s.vx_mps) * PERIOD_NS / 1e9
    pose[:, 1] = SURFACE_TOP_M[1]
    pose[:, 2] = np.where(s.contact, SURFACE_TOP_M[2] - 0.0005, SURFACE_TOP_M[2] + 0.005)
    pose[:, 3] = math.pi
    speed = np.zeros((n, 6))
    speed[:, 0] = s.vx_mps
    speed[:, 5] = -s.omega_radps
    wrench = np.zeros((n, 6))
    wrench[:, 2] = force
    weights = np.array([1.0, 0.9, 0.8, 0.8, 0.9, 1.0])
    shear = np.array([1.0, 0.0, -1.0, -1.0, 0.0, 1.0])
    kpa = 0.8 * force[:, None] * weights + 20.0 * s.vx_mps[:, None] * shear + rng.normal(0, 0.02, (n, 6))
    sync: Fields = {
        "seq": seq, "takktile_seq": seq, "robot_seq": seq, "stamp_ns": stamp,
        "robot_valid": np.ones(n, np.bool_), "pressure_kpa": 100.0 + kpa, "pressure_zeroed_kpa": kpa,
        "pressure_zeroed_counts": np.round(-kpa / 0.15), "temperature_c": np.full((n, 6), 25.0),
        "tcp_pose": pose, "tcp_speed": speed, "tcp_force": wrench,
    }  # fmt: skip
    state: Fields = {
        "seq": seq, "stamp_ns": stamp - STATE_LEAD_NS, "phase": s.phase, "stroke_index": s.stroke,
        "stroke_direction_rad": np.where(s.stroke >= 0, 0.0, math.nan), "commanded_twist": speed,
        "target_force_n": np.full(n, 5.0), "measured_force_n": force,
    }  # fmt: skip
    return sync, state


def trial_info(trial_id: str, surface: str = "planar", axis: str | None = None) -> TrialInfo:
    radius = standard_radius_m(surface)
    return TrialInfo(
        trial_id=trial_id, maneuver="translation", surface=surface, surface_radius_m=radius,
        surface_axis=axis, speed_mps=0.05, target_force_n=5.0, source="simulated",
    )  # fmt: skip


def header(stamp_ns: int) -> object:
    """A std_msgs/Header stamped `stamp_ns` (used as wall time)."""
    time_cls = message_class("builtin_interfaces/msg/Time")
    return message_class("std_msgs/msg/Header")(
        stamp=time_cls(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000), frame_id=""
    )


def messages(
    s: Script, start_ns: int, stamp: Callable[[int], object] = header
) -> Iterator[tuple[int, Any, Any]]:
    """(stamp_ns, /sync/sample, /maneuver/state) of every sample; `stamp` builds the headers."""
    sync, state = fields(s, start_ns)
    sync_cls, state_cls = message_class(SYNC_TYPE), message_class(STATE_TYPE)
    for k in range(s.samples):
        at = int(sync["stamp_ns"][k])
        yield (
            at,
            sync_cls(header=stamp(at), sync_mode=0, robot_age_ns=0, robot_skew_ns=0, **_row(sync, k)),
            state_cls(header=stamp(at - STATE_LEAD_NS), **_row(state, k)),
        )


def _row(values: Fields, k: int) -> dict[str, Any]:
    """Row `k` as message field values: Python scalars and numpy arrays, as the typestore takes them."""
    return {name: (column[k].item() if column.ndim == 1 else column[k]) for name, column in values.items()}


def write_trial(
    path: Path,
    *,
    repeats: int = 1,
    surface: str = "planar",
    axis: str | None = None,
    maneuver: bool = True,
    configuration: Mapping[str, object] | None = None,
) -> Script:
    """Write the scripted trial to `path` (a .mcap) and return its script."""
    s = script(repeats)
    sync, state = fields(s, START_NS)
    streams = Streams(
        stamp_ns=sync["stamp_ns"].astype(np.int64),
        sync=sync,
        state=state if maneuver else None,
        state_lead_ns=STATE_LEAD_NS,
    )
    meta = Metadata(
        trial=trial_info(path.stem, surface, axis),
        rig=RigInfo(alive_map=(63,) + (0,) * 7, frame_rate_hz=100.0),
        software=SoftwareInfo(slipkit_version="test", configuration=dict(configuration or {})),
    )
    write_streams(path, streams, meta)
    return s
