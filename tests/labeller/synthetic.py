"""Synthetic trials with known motion, written with schemas.trial.TrialWriter.

The rig follows the simulated convention: the TCP points down (rotation vector (pi, 0, 0)), the
sensor frame is the TCP frame (z the outward normal, pointing down in the base frame). A motion is
a list of phases; each phase holds a sensor-frame velocity (vx, vy, omega_z) and a normal force.
Base-frame twist of a sensor-frame one under R = Rx(pi): (vx, -vy, 0, 0, 0, -omega_z); the
environment pushes the fingertip up, so the base-frame force is +force_n along z.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from schemas.codec import FixedLayout
from schemas.metadata import ContactInfo, RigInfo, TrialInfo
from schemas.topics import MANEUVER_STATE, SYNC_SAMPLE
from schemas.trial import TrialWriter
from schemas.types import message_class, serialize

PERIOD_NS = 10_000_000
HOME_POSE = (0.4, -0.2, 0.3, math.pi, 0.0, 0.0)
SYNC_TYPE = "slipkit_msgs/msg/SyncSample"
STATE_TYPE = "slipkit_msgs/msg/ManeuverState"
STATE_LEAD_NS = 1_000_000  # each maneuver state precedes its sample by 1 ms


@dataclass(frozen=True)
class Phase:
    """A stretch of constant motion, sensor frame."""

    samples: int
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    omega_radps: float = 0.0
    force_n: float = 5.0
    stroke: int = -1


def static(samples: int, force_n: float = 5.0) -> Phase:
    """Pressing without moving."""
    return Phase(samples, force_n=force_n)


def slide(samples: int, speed_mps: float, direction_deg: float, stroke: int = 0) -> Phase:
    """Sliding at `speed_mps` towards `direction_deg` (sensor frame, from +x towards +y)."""
    rad = math.radians(direction_deg)
    return Phase(samples, speed_mps * math.cos(rad), speed_mps * math.sin(rad), stroke=stroke)


def rotate(samples: int, omega_radps: float, stroke: int = 0) -> Phase:
    """Turning about the sensor normal."""
    return Phase(samples, omega_radps=omega_radps, stroke=stroke)


@dataclass(frozen=True, kw_only=True)
class Recording:
    """Per-sample arrays of a synthetic trial (sensor-frame truth and base-frame messages)."""

    stamp_ns: npt.NDArray[np.int64]
    takktile_seq: npt.NDArray[np.int64]
    robot_valid: npt.NDArray[np.bool_]
    sensor_twist: npt.NDArray[np.float64]  # (n, 3) vx vy omega_z
    force_n: npt.NDArray[np.float64]
    stroke: npt.NDArray[np.int64]
    counts: npt.NDArray[np.float64]  # (n, 6)


def build(
    phases: Sequence[Phase],
    *,
    gaps_after: Sequence[int] = (),
    seq_jumps_after: Sequence[int] = (),
    invalid_rows: Sequence[int] = (),
    seed: int = 0,
    period_ns: int = PERIOD_NS,
) -> Recording:
    """The arrays of a trial made of `phases`; gaps of 5 periods after the given rows."""
    n = sum(p.samples for p in phases)
    twist = np.concatenate([np.tile((p.vx_mps, p.vy_mps, p.omega_radps), (p.samples, 1)) for p in phases])
    force = np.concatenate([np.full(p.samples, p.force_n) for p in phases])
    stroke = np.concatenate([np.full(p.samples, p.stroke) for p in phases])
    step = np.full(n, period_ns, dtype=np.int64)
    step[0] = 1_000_000_000
    step[np.asarray(gaps_after, dtype=np.int64) + 1] = 5 * period_ns
    seq_step = np.ones(n, dtype=np.int64)
    seq_step[0] = 0
    seq_step[np.asarray(seq_jumps_after, dtype=np.int64) + 1] = 3
    valid = np.ones(n, dtype=np.bool_)
    valid[np.asarray(invalid_rows, dtype=np.int64)] = False
    rng = np.random.default_rng(seed)
    base = -40.0 * force[:, None] * np.array([1.0, 0.9, 0.8, 0.8, 0.9, 1.0])
    shear = 2000.0 * twist[:, 0:1] * np.array([1.0, 0.0, -1.0, -1.0, 0.0, 1.0])
    counts = np.round(base + shear + rng.normal(0.0, 1.0, (n, 6)))
    return Recording(
        stamp_ns=np.cumsum(step),
        takktile_seq=np.cumsum(seq_step),
        robot_valid=valid,
        sensor_twist=twist,
        force_n=force,
        stroke=stroke,
        counts=counts,
    )


@dataclass(frozen=True, kw_only=True)
class TrialSpec:
    """What to write: metadata and motion."""

    trial_id: str
    phases: Sequence[Phase]
    maneuver: str = "translation"
    surface: str = "planar"
    surface_axis: str | None = None
    speed_mps: float | None = 0.05
    direction_deg: float | None = 0.0
    target_force_n: float | None = 5.0
    gaps_after: Sequence[int] = ()
    seq_jumps_after: Sequence[int] = ()
    invalid_rows: Sequence[int] = ()
    with_maneuver: bool = False
    sensor_to_tcp: tuple[float, ...] = field(default=(0.0,) * 6)
    seed: int = 0
    period_ns: int = PERIOD_NS  # the frame period of the stamps (and of rig.frame_rate_hz)
    # Changes the /sync/sample field arrays in place before encoding (e.g. NaN pressures).
    edit: Callable[[dict[str, npt.NDArray[np.generic]]], None] | None = None
    contact: ContactInfo | None = None  # the `contact` record (None: a trial from before issue 14)


def trial_info(spec: TrialSpec) -> TrialInfo:
    """The trial metadata of a spec."""
    radius = None if spec.surface == "planar" else (0.0381 if spec.surface == "sphere" else 0.0508)
    return TrialInfo(
        trial_id=spec.trial_id,
        maneuver=spec.maneuver,
        surface=spec.surface,
        surface_radius_m=radius,
        surface_axis=spec.surface_axis,
        speed_mps=spec.speed_mps,
        direction_deg=spec.direction_deg,
        target_force_n=spec.target_force_n,
        source="simulated",
    )


def encode_rows(typename: str, template: object, fields: dict[str, npt.NDArray[np.generic]]) -> list[bytes]:
    """CDR bytes of n messages sharing `template`'s layout, with `fields` (n or (n, k) arrays).

    The header stamp is set from the `header_stamp_ns` field; leaves not given keep the template's
    value. Vectorised: one numpy assignment per field, not one serialisation per message.
    """
    first = serialize(template, typename)
    layout = FixedLayout.of(typename, first)
    n = len(next(iter(fields.values())))
    rows = np.tile(np.frombuffer(first, dtype=np.uint8), (n, 1))
    for leaf in layout.leaves:
        if leaf.kind == "time" and "header_stamp_ns" in fields:
            stamp = fields["header_stamp_ns"].astype(np.int64)
            sec = (stamp // 1_000_000_000).astype("<i4")
            nsec = (stamp % 1_000_000_000).astype("<u4")
            rows[:, leaf.offset : leaf.offset + 4] = sec.view(np.uint8).reshape(n, 4)
            rows[:, leaf.offset + 4 : leaf.offset + 8] = nsec.view(np.uint8).reshape(n, 4)
        elif leaf.kind == "prim" and leaf.name in fields:
            dtype = np.dtype(leaf.dtype)
            count = 1 if leaf.count is None else leaf.count
            values = np.ascontiguousarray(fields[leaf.name].reshape(n, count), dtype=dtype)
            width = dtype.itemsize * count
            rows[:, leaf.offset : leaf.offset + width] = values.view(np.uint8).reshape(n, width)
    return [row.tobytes() for row in rows]


def _sync_fields(rec: Recording, wall: npt.NDArray[np.int64]) -> dict[str, npt.NDArray[np.generic]]:
    n = rec.stamp_ns.shape[0]
    twist = rec.sensor_twist
    zeros = np.zeros(n)
    speed = np.stack([twist[:, 0], -twist[:, 1], zeros, zeros, zeros, -twist[:, 2]], axis=1)
    force = np.stack([zeros, zeros, rec.force_n, zeros, zeros, zeros], axis=1)
    return {
        "header_stamp_ns": wall,
        "seq": np.arange(n, dtype=np.uint64),
        "takktile_seq": rec.takktile_seq.astype(np.uint64),
        "robot_seq": np.arange(n, dtype=np.uint64),
        "stamp_ns": rec.stamp_ns,
        "robot_valid": rec.robot_valid,
        "pressure_kpa": 100.0 + rec.counts * 0.005,
        "pressure_zeroed_kpa": rec.counts * 0.005,
        "pressure_zeroed_counts": rec.counts,
        "temperature_c": np.full((n, 6), 25.0),
        "tcp_pose": np.tile(np.asarray(HOME_POSE), (n, 1)),
        "tcp_speed": speed,
        "tcp_force": force,
    }


def _state_fields(rec: Recording, wall: npt.NDArray[np.int64]) -> dict[str, npt.NDArray[np.generic]]:
    n = rec.stamp_ns.shape[0]
    stroke = rec.stroke.astype(np.int32)
    return {
        "header_stamp_ns": wall,
        "seq": np.arange(n, dtype=np.uint64),
        "stamp_ns": rec.stamp_ns - STATE_LEAD_NS,
        "phase": np.where(stroke >= 0, 4, 3).astype(np.uint8),
        "stroke_index": stroke,
        "stroke_direction_rad": np.where(stroke >= 0, 0.0, np.nan),
        "measured_force_n": rec.force_n,
        "target_force_n": np.full(n, 5.0),
    }


def write_trial(folder: Path, spec: TrialSpec) -> Path:
    """Write the trial `<folder>/<trial_id>.mcap` and return its path."""
    rec = build(
        spec.phases,
        gaps_after=spec.gaps_after,
        seq_jumps_after=spec.seq_jumps_after,
        invalid_rows=spec.invalid_rows,
        seed=spec.seed,
        period_ns=spec.period_ns,
    )
    path = folder / f"{spec.trial_id}.mcap"
    rig = RigInfo(
        alive_map=(63,) + (0,) * 7, sensor_to_tcp=spec.sensor_to_tcp, frame_rate_hz=1e9 / spec.period_ns
    )
    streams = [(SYNC_SAMPLE, SYNC_TYPE, 0, _sync_fields)]
    if spec.with_maneuver:
        streams.append((MANEUVER_STATE, STATE_TYPE, STATE_LEAD_NS, _state_fields))
    records = (spec.contact,) if spec.contact is not None else ()
    with TrialWriter(path, trial=trial_info(spec), rig=rig, records=records) as w:
        encoded = []
        for topic, typename, lead_ns, fields in streams:
            stamps = rec.stamp_ns - lead_ns
            wall = np.asarray([w.wall_ns(int(t)) for t in stamps[:1]], dtype=np.int64)[0] + (
                stamps - stamps[0]
            )
            template = message_class(typename)(**_template_kwargs(typename, w))
            values = fields(rec, wall)
            if spec.edit is not None and topic == SYNC_SAMPLE:
                spec.edit(values)
            encoded.append((topic, typename, stamps, encode_rows(typename, template, values)))
        for k in range(rec.stamp_ns.shape[0]):
            for topic, typename, stamps, rows in encoded:
                w.write_cdr_many(topic, typename, rows[k : k + 1], stamps[k : k + 1])
    return path


def _template_kwargs(typename: str, w: TrialWriter) -> dict[str, object]:
    header = w.header(0)
    if typename == SYNC_TYPE:
        z = np.zeros(6)
        return {
            "header": header,
            "seq": 0,
            "takktile_seq": 0,
            "robot_seq": 0,
            "stamp_ns": 0,
            "sync_mode": 0,
            "robot_valid": True,
            "robot_age_ns": 0,
            "robot_skew_ns": 0,
            "pressure_kpa": z,
            "pressure_zeroed_kpa": z,
            "pressure_zeroed_counts": z,
            "temperature_c": z,
            "tcp_pose": z,
            "tcp_speed": z,
            "tcp_force": z,
        }
    return {
        "header": header,
        "seq": 0,
        "stamp_ns": 0,
        "phase": 0,
        "stroke_index": -1,
        "stroke_direction_rad": 0.0,
        "commanded_twist": np.zeros(6),
        "target_force_n": 0.0,
        "measured_force_n": 0.0,
    }
