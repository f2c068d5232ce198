"""A recorded trial as the replay rig serves it: the raw streams and the board it came from.

`RecordedTrial.load(path)` reads, through `schemas` only, the two raw streams a live rig would
produce again: `/robot/state` (the arm's RTDE samples) and `/takktile/raw` (the barometers'
10-bit counts), with the board's identity and the MPL115A2 coefficients of the trial's
`calibration` record. Both streams are put on one timeline, the recording's host monotonic clock
(each sample's `sample_ns`: when it was sampled, not received), so they stay aligned as recorded;
`t0_ns` is the earlier of the two first samples.

A trial the replay cannot serve faithfully is refused with a `ReplayTrialError`: missing, not a
trial, damaged, still `.partial`, without one of the raw streams, or without calibration.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import polars as pl

from schemas import topics
from schemas.errors import TrialError
from schemas.metadata import Calibration, RigInfo
from schemas.trial import PARTIAL_SUFFIX, TrialReader, check_trial_path
from sim.errors import SimError
from sim.takktile_chips import alive_sensors, coefficient_memory

_E_SERIES_MAJOR = 5
ADC_COUNTS = 1024  # Padc and Tadc are 10-bit


class ReplayTrialError(SimError, ValueError):
    """A trial the replay rig cannot serve (missing, damaged, partial, or lacking what it needs)."""


@dataclass(frozen=True, kw_only=True, eq=False)
class RecordedTrial:
    """The raw streams of one trial on the recording's host monotonic clock (ns)."""

    path: Path
    robot_ns: npt.NDArray[np.int64]  # (n,) sample time of each RTDE sample, increasing
    tcp_pose: npt.NDArray[np.float64]  # (n, 6)
    tcp_speed: npt.NDArray[np.float64]  # (n, 6)
    tcp_force: npt.NDArray[np.float64]  # (n, 6)
    frame_ns: npt.NDArray[np.int64]  # (m,) sample time of each TakkTile frame, increasing
    padc: npt.NDArray[np.int32]  # (m, k) Padc per alive barometer, row-major
    tadc: npt.NDArray[np.int32]  # (m, k) Tadc, same order
    alive_map: tuple[int, ...]  # 8 row bitmasks, as the board's scan found them
    coefficient_bytes: bytes  # the chips' coefficient registers, 8 bytes per alive barometer
    serial: str
    unit: int  # the board row the trial's /sync/sample came from
    controller_version: str  # as the controller reported it ("" if unknown)

    @property
    def t0_ns(self) -> int:
        return int(min(self.robot_ns[0], self.frame_ns[0]))

    @property
    def duration_ns(self) -> int:
        """From the first sample of either stream to the last of either."""
        return int(max(self.robot_ns[-1], self.frame_ns[-1])) - self.t0_ns

    @property
    def frame_period_ns(self) -> int:
        """The median interval between frames (the board's period when recorded)."""
        if len(self.frame_ns) < 2:
            return 10_000_000
        return int(np.median(np.diff(self.frame_ns)))

    @property
    def e_series(self) -> bool:
        """Whether the trial's controller was an e-Series (PolyScope 5): its version says so."""
        for word in self.controller_version.split():
            head = word.split(".")[0]
            if head.isdigit() and "." in word:
                return int(head) >= _E_SERIES_MAJOR
        return False

    @classmethod
    def load(cls, path: Path) -> RecordedTrial:
        """Read `path`; ReplayTrialError when it cannot be replayed (the reason in the message)."""
        if path.name.endswith(PARTIAL_SUFFIX):
            raise ReplayTrialError(
                f"{path}: the trial was never finished (a .partial file); recover it first with "
                f"`slipkit recover {path}` and replay the recovered trial"
            )
        try:
            check_trial_path(path)
            with TrialReader(path) as reader:
                if not reader.finished:
                    raise ReplayTrialError(
                        f"{path}: an unfinished trial (no index: its recording was cut short, or the "
                        f"file is truncated); recover it first with `slipkit recover {path}`"
                    )
                rig, calibration = reader.rig, reader.calibration
                counts = reader.message_counts()
                missing = [t for t in (topics.ROBOT_STATE, topics.TAKKTILE_RAW) if not counts.get(t)]
                if missing:
                    raise ReplayTrialError(
                        f"{path}: no {' or '.join(missing)} messages; the replay rig serves a trial's "
                        "raw streams (a trial recorded with slipkit record or slipkit run has them)"
                    )
                robot = reader.frame(topics.ROBOT_STATE)
                raw = reader.frame(topics.TAKKTILE_RAW)
        except TrialError as exc:
            raise ReplayTrialError(f"cannot replay {path}: {exc}") from exc
        if rig is None:
            raise ReplayTrialError(f"{path}: no rig record; the board's alive map is unknown")
        chips = _coefficients(path, rig, calibration)
        return cls._from_frames(path, robot, raw, rig, chips)

    @classmethod
    def _from_frames(
        cls, path: Path, robot: pl.DataFrame, raw: pl.DataFrame, rig: RigInfo, chips: bytes
    ) -> RecordedTrial:
        k = len(alive_sensors(rig.alive_map))
        p_cols, t_cols = [f"pressure_adc_{i}" for i in range(k)], [f"temperature_adc_{i}" for i in range(k)]
        if any(c not in raw.columns for c in p_cols + t_cols) or f"pressure_adc_{k}" in raw.columns:
            raise ReplayTrialError(
                f"{path}: /takktile/raw does not hold one count per alive barometer ({k}, from the "
                "rig record's alive map) in every frame"
            )
        robot = _ordered(robot, "sample_ns", "receive_ns")
        raw = _ordered(raw, "sample_ns", "receive_ns")
        adc = raw.select(p_cols + t_cols).to_numpy()
        if adc.dtype.kind not in "iu" or adc.size == 0 or adc.min() < 0 or adc.max() >= ADC_COUNTS:
            raise ReplayTrialError(
                f"{path}: /takktile/raw holds frames with another alive map or counts outside 0..1023; "
                "a board sends 10-bit counts for the barometers its scan found"
            )

        def block(frame: pl.DataFrame, name: str) -> npt.NDArray[np.float64]:
            return frame.select([f"{name}_{i}" for i in range(6)]).to_numpy().astype(np.float64)

        return cls(
            path=path,
            robot_ns=robot["t_ns"].to_numpy().astype(np.int64),
            tcp_pose=block(robot, "tcp_pose"),
            tcp_speed=block(robot, "tcp_speed"),
            tcp_force=block(robot, "tcp_force"),
            frame_ns=raw["t_ns"].to_numpy().astype(np.int64),
            padc=raw.select(p_cols).to_numpy().astype(np.int32),
            tadc=raw.select(t_cols).to_numpy().astype(np.int32),
            alive_map=tuple(rig.alive_map),
            coefficient_bytes=chips,
            serial=rig.takktile_serial,
            unit=rig.unit,
            controller_version=rig.controller_version,
        )


def _ordered(frame: pl.DataFrame, stamp: str, fallback: str) -> pl.DataFrame:
    """Rows in sample-time order as `t_ns`, one per time (a repeated stamp keeps its first row).

    Trials from before `sample_ns` existed hold zeros there: their receive time stands in.
    """
    column = stamp if stamp in frame.columns and bool((frame[stamp] > 0).all()) else fallback
    out = frame.with_columns(pl.col(column).cast(pl.Int64).alias("t_ns")).sort("t_ns", maintain_order=True)
    return out.unique("t_ns", keep="first", maintain_order=True)


def _coefficients(path: Path, rig: RigInfo, calibration: Calibration | None) -> bytes:
    """The chips' coefficient registers of every alive barometer, row-major, from the calibration.

    A barometer whose recorded coefficients were another sensor's (the firmware's uint8 buffer,
    `coefficients_of`) gets those: its own were never read, and the recorder compensated with them.
    """
    alive = alive_sensors(rig.alive_map)
    by_cell = {(b.row, b.column): b for b in (calibration.barometers if calibration else ())}
    missing = [rc for rc in alive if rc not in by_cell]
    if calibration is None or missing:
        what = "no calibration record" if calibration is None else f"no coefficients for {missing}"
        raise ReplayTrialError(
            f"{path}: {what}; the replayed board needs the MPL115A2 coefficients of every alive "
            "barometer so that a recorder compensates its counts as the trial did"
        )
    cells = [by_cell[rc] for rc in alive]
    try:
        return coefficient_memory(
            a0=[b.a0 for b in cells],
            b1=[b.b1 for b in cells],
            b2=[b.b2 for b in cells],
            c12=[b.c12 for b in cells],
        )
    except ValueError as exc:
        raise ReplayTrialError(f"{path}: calibration coefficients no MPL115A2 can hold: {exc}") from exc
