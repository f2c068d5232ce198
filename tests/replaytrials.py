"""A trial to replay: recorded live from the simulated rig, the arm sliding and turning.

Its /sync/sample was made by the live loop (ground truth for a replay); its raw streams and
calibration are what `recorder.replay` plays back.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl
import rtde_control

from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingSession
from recorder.sync import SyncBatch
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader
from sim.launcher import SimRig
from slipkit.devices import open_ft300, open_robot, open_takktile, sim_ft300_mount, sim_ft300_url

#: The /sync/sample columns a sync batch carries (everything but the header and log time).
SYNC_COLUMNS = (
    "seq", "takktile_seq", "robot_seq", "stamp_ns", "robot_valid", "robot_age_ns", "robot_skew_ns",
    *(f"{name}_{i}" for name in ("pressure_kpa", "pressure_zeroed_kpa", "pressure_zeroed_counts",
                                 "temperature_c", "tcp_pose", "tcp_speed", "tcp_force") for i in range(6)),
)  # fmt: skip


def record_moving_trial(rig: SimRig, out_dir: Path, name: str, *, ft300: bool = False) -> Path:
    """~2 s: at rest, a slide along x turning about z, at rest again; returns the finished trial.

    `ft300`: the rig's FT300 (through its URCap) is the force source, recorded on /ft/wrench."""
    rig.faults.reset()
    url, mount = sim_ft300_url(rig.ft300_urcap_address), sim_ft300_mount()
    force: dict[str, Any] = {"force_source": "ft300", "force_url": url, "force_mount": mount} if ft300 else {}
    rig_config = RigConfig(robot_url=rig.robot_url, **force)
    config = RecorderConfig(out_dir=out_dir, trial=TrialInfo(trial_id=name), rig=rig_config)
    # Before the session: ur-rtde's constructor holds the GIL for ~60 ms (readers would stall).
    ctrl = rtde_control.RTDEControlInterface(rig.host)
    session = RecordingSession(
        config,
        takktile=lambda: open_takktile(rig.takktile_url),
        robot=lambda: open_robot(rig.robot_url),
        wrench=(lambda: open_ft300(url, mount)) if ft300 else None,
    )
    try:
        session.start()
        time.sleep(0.4)  # the trial's length, not a wait for a condition
        ctrl.speedL([0.04, 0.0, 0, 0, 0, 0.3], 0.5)
        time.sleep(1.0)
        ctrl.speedStop()
        time.sleep(0.5)
    finally:
        ctrl.stopScript()
        ctrl.disconnect()
        result = session.stop()
    assert result.complete
    return result.path


def recorded_sync(path: Path) -> pl.DataFrame:
    """The trial's /sync/sample rows, the batch columns only."""
    with TrialReader(path) as reader:
        return reader.frame(topics.SYNC_SAMPLE).select(SYNC_COLUMNS)


class Collector:
    """A replay consumer keeping everything it is given."""

    def __init__(self) -> None:
        self.batches: list[SyncBatch] = []
        self.robots = 0
        self.frames = 0
        self.trials: list[tuple[str, Path]] = []

    def on_sync_batch(self, batch: SyncBatch) -> None:
        self.batches.append(batch)

    def on_robots(self, samples: Sequence[object]) -> None:
        self.robots += len(samples)

    def on_frames(self, frames: Sequence[object], compensated: Sequence[object]) -> None:
        self.frames += len(frames)

    def on_trial_start(self, path: Path) -> None:
        self.trials.append(("start", path))

    def on_trial_end(self, path: Path) -> None:
        self.trials.append(("end", path))

    def frame(self, like: pl.DataFrame) -> pl.DataFrame:
        """The batches' rows as /sync/sample columns, in `like`'s types."""
        return batches_frame(self.batches).cast(like.schema)  # type: ignore[arg-type]


def batches_frame(batches: Sequence[SyncBatch]) -> pl.DataFrame:
    """Sync batches as one frame of /sync/sample columns (TrialReader's names)."""

    def cat(get: Callable[[SyncBatch], npt.NDArray[Any]]) -> npt.NDArray[Any]:
        return np.concatenate([get(b) for b in batches]) if batches else np.zeros(0)

    columns: dict[str, npt.NDArray[Any]] = {
        "seq": cat(lambda b: b.seq),
        "takktile_seq": cat(lambda b: b.takktile_seq),
        "robot_seq": cat(lambda b: b.robot.seq),
        "stamp_ns": cat(lambda b: b.stamp_ns),
        "robot_valid": cat(lambda b: b.robot.valid),
        "robot_age_ns": cat(lambda b: b.robot.age_ns),
        "robot_skew_ns": cat(lambda b: b.robot.skew_ns),
    }
    vectors: dict[str, Callable[[SyncBatch], npt.NDArray[Any]]] = {
        "pressure_kpa": lambda b: b.pressure_kpa,
        "pressure_zeroed_kpa": lambda b: b.pressure_zeroed_kpa,
        "pressure_zeroed_counts": lambda b: b.pressure_zeroed_counts,
        "temperature_c": lambda b: b.temperature_c,
        "tcp_pose": lambda b: b.robot.tcp_pose,
        "tcp_speed": lambda b: b.robot.tcp_speed,
        "tcp_force": lambda b: b.robot.tcp_force,
    }
    for name, get in vectors.items():
        values = cat(get).reshape(-1, 6)
        for i in range(6):
            columns[f"{name}_{i}"] = values[:, i]
    return pl.DataFrame(columns)
