"""Synthetic trials: the one builder of trial files for the simulator's demo data, tests and benchmarks.

No physics here (that is `sim.world`): a script gives every sample's field values as arrays
(`Streams`), and `write_streams` encodes them with the messages' fixed layouts (one numpy
assignment per field, not one serialisation per message) and writes them through the TrialWriter
on a virtual clock, so a trial flushes every 0.5 s of its data, like a live recording, and the
same script always gives the same bytes. Scripts: `SyntheticTrial` here (static, a slide along x,
static, a rotation), `sim.synthetic_phases` (motions made of phases, with gaps, frame-counter
jumps and invalid rows) and `sim.synthetic_maneuver` (a whole maneuver with its /maneuver/state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from schemas.codec import encode_columns
from schemas.metadata import Calibration, MetadataRecord, RigInfo, SoftwareInfo, TrialInfo
from schemas.topics import MANEUVER_STATE, SYNC_SAMPLE, TAKKTILE_PRESSURE, TAKKTILE_RAW
from schemas.types import message_class, serialize
from schemas.writer import TrialWriter, WriterConfig

PERIOD_NS = 10_000_000  # 100 Hz
WALL_ANCHOR_NS = 1_700_000_000_000_000_000  # the wall clock at the virtual clock's zero
SYNC_TYPE = "slipkit_msgs/msg/SyncSample"
STATE_TYPE = "slipkit_msgs/msg/ManeuverState"
RAW_TYPE = "slipkit_msgs/msg/TakkTileRaw"
PRESSURE_TYPE = "slipkit_msgs/msg/TakkTilePressure"
SYNTHETIC_RIG = RigInfo(alive_map=(63, 0, 0, 0, 0, 0, 0, 0), takktile_url="synthetic", robot_url="synthetic")

#: Per-field arrays of one stream: n values, or (n, k) for array fields; the header is set apart.
Fields = dict[str, npt.NDArray[np.generic]]


@dataclass(frozen=True, kw_only=True)
class Streams:
    """The field values of every sample of a trial (n rows in every array, sample order)."""

    stamp_ns: npt.NDArray[np.int64]  # host monotonic stamp of each sample (the virtual clock)
    sync: Fields  # /sync/sample
    frame_id: str = ""  # of the /sync/sample headers
    state: Fields | None = None  # /maneuver/state, stamped `state_lead_ns` before its sample
    state_lead_ns: int = 0
    raw: Fields | None = None  # /takktile/raw
    pressure: Fields | None = None  # /takktile/pressure


@dataclass(frozen=True, kw_only=True)
class Metadata:
    """The metadata records of a synthetic trial."""

    trial: TrialInfo
    rig: RigInfo = SYNTHETIC_RIG
    calibration: Calibration = field(default_factory=Calibration)
    software: SoftwareInfo = field(default_factory=lambda: SoftwareInfo(slipkit_version="synthetic"))
    records: tuple[MetadataRecord, ...] = ()  # further records (the `contact` record)
    config: WriterConfig = field(default_factory=WriterConfig)


def encode_rows(typename: str, template: object, fields: Fields) -> list[bytes]:
    """CDR bytes of n messages sharing `template`'s layout, with `fields` (n or (n, k) arrays, named
    as the trial reader's columns: `header_stamp_ns` in wall ns); leaves not given keep the
    template's value."""
    rows = encode_columns(typename, serialize(template, typename), fields)
    return [row.tobytes() for row in rows]


def template(typename: str, header: object) -> object:
    """A message of `typename` with `header` and every other field zero (the layout to fill)."""
    z6 = np.zeros(6)
    u6 = np.zeros(6, np.uint16)
    kwargs: dict[str, dict[str, object]] = {
        SYNC_TYPE: {
            "seq": 0, "takktile_seq": 0, "robot_seq": 0, "stamp_ns": 0, "sync_mode": 0,
            "robot_valid": True, "robot_age_ns": 0, "robot_skew_ns": 0, "pressure_kpa": z6,
            "pressure_zeroed_kpa": z6, "pressure_zeroed_counts": z6, "temperature_c": z6,
            "tcp_pose": z6, "tcp_speed": z6, "tcp_force": z6,
        },
        STATE_TYPE: {
            "seq": 0, "stamp_ns": 0, "phase": 0, "stroke_index": -1, "stroke_direction_rad": 0.0,
            "commanded_twist": z6, "target_force_n": 0.0, "measured_force_n": 0.0,
        },
        RAW_TYPE: {"seq": 0, "receive_ns": 0, "sample_ns": 0, "pressure_adc": u6, "temperature_adc": u6},
        PRESSURE_TYPE: {"seq": 0, "pressure_kpa": z6, "pressure_zeroed_kpa": z6, "temperature_c": z6},
    }  # fmt: skip
    return message_class(typename)(header=header, **kwargs[typename])


def write_streams(path: Path, streams: Streams, meta: Metadata) -> Path:
    """Write the finished trial `path` (a .mcap) of `streams`; per sample: raw, pressure, sync, state."""
    clock = [0]
    with TrialWriter(
        path,
        trial=meta.trial,
        rig=meta.rig,
        calibration=meta.calibration,
        software=meta.software,
        records=meta.records,
        config=meta.config,
        monotonic_ns=lambda: clock[0],
        wall_ns=lambda: WALL_ANCHOR_NS,
    ) as writer:
        planned = [
            (TAKKTILE_RAW, RAW_TYPE, streams.raw, 0, ""),
            (TAKKTILE_PRESSURE, PRESSURE_TYPE, streams.pressure, 0, ""),
            (SYNC_SAMPLE, SYNC_TYPE, streams.sync, 0, streams.frame_id),
            (MANEUVER_STATE, STATE_TYPE, streams.state, streams.state_lead_ns, ""),
        ]
        encoded: list[tuple[str, str, npt.NDArray[np.int64], list[bytes]]] = []
        for topic, typename, values, lead_ns, frame_id in planned:
            if values is None:
                continue
            stamps = streams.stamp_ns - lead_ns
            wall = stamps + (writer.anchor[1] - writer.anchor[0])  # as TrialWriter.wall_ns
            rows = encode_rows(
                typename, template(typename, writer.header(0, frame_id)), {"header_stamp_ns": wall, **values}
            )
            encoded.append((topic, typename, stamps, rows))
        for k, stamp in enumerate(streams.stamp_ns.tolist()):
            clock[0] = stamp
            for topic, typename, stamps, rows in encoded:
                writer.write_cdr_many(topic, typename, rows[k : k + 1], stamps[k : k + 1])
    return path


# -- the default script ------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class SyntheticTrial:
    """Parameters of the default synthetic trial: static, a slide along x, static, a rotation."""

    duration_s: float = 10.0
    speed_mps: float = 0.05
    omega_radps: float = 1.0
    seed: int = 0
    raw_streams: bool = False  # also write /takktile/raw and /takktile/pressure

    def __post_init__(self) -> None:
        if self.duration_s <= 0:
            raise ValueError(f"duration_s must be > 0, got {self.duration_s}")


def motion(n: int, cfg: SyntheticTrial) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Base-frame TCP speed (n, 6) and pose (n, 6) of the scripted motion, sample by sample."""
    phase = (np.arange(n) * 4 // max(n, 1)).astype(int)  # 0 static, 1 slide, 2 static, 3 rotate
    speed = np.zeros((n, 6))
    speed[phase == 1, 0] = cfg.speed_mps
    speed[phase == 3, 5] = -cfg.omega_radps  # TCP points down: sensor +z is base -z
    pose = np.zeros((n, 6))
    pose[:, 0] = np.cumsum(speed[:, 0]) * PERIOD_NS / 1e9
    pose[:, 2] = 0.199
    pose[:, 3] = math.pi
    return speed, pose


def synthetic_streams(cfg: SyntheticTrial) -> Streams:
    """The streams of `cfg`: pressures that respond to contact and motion, a 5 N normal force."""
    n = int(cfg.duration_s * 100)
    rng = np.random.default_rng(cfg.seed)
    speed, pose = motion(n, cfg)
    moving = np.linalg.norm(speed[:, :2], axis=1) + np.abs(speed[:, 5]) * 0.015
    counts = (
        -300.0
        + rng.normal(0.0, 1.0, (n, 6))
        + 40.0 * np.sin(np.arange(n)[:, None] * 0.7) * (moving[:, None] > 0)
    )
    kpa = 101.3 - counts * 0.126
    force = np.zeros((n, 6))
    force[:, 2] = 5.0 + rng.normal(0.0, 0.05, n)
    stamp = np.arange(n, dtype=np.int64) * PERIOD_NS
    seq = np.arange(n, dtype=np.uint64)
    celsius = np.full((n, 6), 25.0)
    sync: Fields = {
        "seq": seq, "takktile_seq": seq, "robot_seq": seq, "stamp_ns": stamp,
        "robot_valid": np.ones(n, np.bool_), "robot_age_ns": np.full(n, 2_000_000),
        "pressure_kpa": kpa, "pressure_zeroed_kpa": kpa - 101.3, "pressure_zeroed_counts": counts,
        "temperature_c": celsius, "tcp_pose": pose, "tcp_speed": speed, "tcp_force": force,
    }  # fmt: skip
    if not cfg.raw_streams:
        return Streams(stamp_ns=stamp, sync=sync, frame_id="fingertip")
    raw: Fields = {
        "seq": seq, "receive_ns": stamp, "sample_ns": stamp,
        "pressure_adc": np.clip(500 + counts, 0, 1023).astype(np.uint16),
        "temperature_adc": np.full((n, 6), 498, np.uint16),
    }  # fmt: skip
    pressure: Fields = {
        "seq": seq, "pressure_kpa": kpa, "pressure_zeroed_kpa": kpa - 101.3, "temperature_c": celsius
    }  # fmt: skip
    return Streams(stamp_ns=stamp, sync=sync, frame_id="fingertip", raw=raw, pressure=pressure)


def write_synthetic_trial(
    path: Path, cfg: SyntheticTrial | None = None, trial: TrialInfo | None = None
) -> Path:
    """Write a finished trial of `cfg.duration_s` seconds at 100 Hz to `path`."""
    cfg = cfg or SyntheticTrial()
    trial = trial or TrialInfo(trial_id=path.name.removesuffix(".mcap"), maneuver="free", source="simulated")
    return write_streams(path, synthetic_streams(cfg), Metadata(trial=trial))
