"""Fake devices implementing `recorder.sources` protocols, for the pure recorder tests.

They stand in for *our* Protocols (not for ur-rtde or pyusb): the real clients are tested against
the simulated rig.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from recorder.handlers import Stamped
from recorder.sources import Compensated, FrameLike, RobotSample
from recorder.sync import SyncBatch
from recorder.wrench import WrenchSample


@dataclass(frozen=True)
class Tick:
    """A minimal timestamped sample."""

    receive_ns: int
    value: int = 0


@dataclass(frozen=True)
class Frame:
    """A RawFrame-like TakkTile frame."""

    receive_ns: int
    pressure_adc: np.ndarray = field(default_factory=lambda: np.zeros(6, dtype=np.uint16))
    temperature_adc: np.ndarray = field(default_factory=lambda: np.full(6, 500, dtype=np.uint16))
    sampled_ns: int | None = None  # default: sampled when received

    @property
    def sample_ns(self) -> int:
        return self.receive_ns if self.sampled_ns is None else self.sampled_ns


class QueueSource:
    """A live source fed by the test; `lose()`/`restore()` simulate unplug and replug."""

    def __init__(self, name: str = "fake") -> None:
        self._name = name
        self._queue: queue.Queue[object] = queue.Queue()
        self._lost = threading.Event()
        self.reconnect_attempts = 0
        self.closed = False

    @property
    def name(self) -> str:
        return self._name

    def put(self, sample: object) -> None:
        self._queue.put(sample)

    def lose(self) -> None:
        self._lost.set()

    def restore(self) -> None:
        self._lost.clear()

    def connect(self) -> None:
        return None

    def read(self, timeout_ms: int) -> object | None:
        if self._lost.is_set():
            raise ConnectionError(f"{self._name} unplugged")
        try:
            return self._queue.get(timeout=timeout_ms / 1000)
        except queue.Empty:
            return None

    def reconnect(self) -> None:
        self.reconnect_attempts += 1
        if self._lost.is_set():
            raise ConnectionError(f"{self._name} still unplugged")

    def close(self) -> None:
        self.closed = True


def robot_sample(t_ns: int, *, x: float = 0.0, vx: float = 0.0, latency_ns: int = 0) -> RobotSample:
    """A robot sample taken at `t_ns` (controller time = host time), received `latency_ns` later."""
    return RobotSample(
        controller_time_s=t_ns / 1e9,
        receive_ns=t_ns + latency_ns,
        sample_ns=t_ns,
        tcp_pose=(x, 0.0, 0.1, 0.0, 0.0, 0.0),
        tcp_speed=(vx, 0.0, 0.0, 0.0, 0.0, 0.0),
        tcp_force=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0),
    )


def compensate(frame: FrameLike) -> Compensated:
    """Pressure = Padc as kPa, for checking the channel mapping."""
    adc = np.asarray(frame.pressure_adc, dtype=np.float64)
    return Compensated(
        pressure_kpa=adc,
        pressure_zeroed_kpa=adc - 1.0,
        temperature_c=np.full(adc.shape, 25.0),
        pressure_zeroed_counts=adc - 2.0,
    )


@dataclass(frozen=True)
class RobotRow:
    """One frame's robot state out of a `RobotRows` (plain values, for assertions)."""

    valid: bool
    seq: int
    age_ns: int
    skew_ns: int
    bracketed: bool
    tcp_pose: tuple[float, ...]
    tcp_speed: tuple[float, ...]
    tcp_force: tuple[float, ...]


@dataclass(frozen=True)
class SyncRow:
    """One `/sync/sample` out of a `SyncBatch` (plain values, for assertions)."""

    seq: int
    takktile_seq: int
    stamp_ns: int
    mode: str
    robot: RobotRow
    pressure_kpa: tuple[float, ...]
    pressure_zeroed_kpa: tuple[float, ...]
    pressure_zeroed_counts: tuple[float, ...]
    temperature_c: tuple[float, ...]


def sync_rows(batch: SyncBatch) -> list[SyncRow]:
    r = batch.robot
    return [
        SyncRow(
            seq=int(batch.seq[i]),
            takktile_seq=int(batch.takktile_seq[i]),
            stamp_ns=int(batch.stamp_ns[i]),
            mode=batch.mode,
            robot=RobotRow(
                valid=bool(r.valid[i]),
                seq=int(r.seq[i]),
                age_ns=int(r.age_ns[i]),
                skew_ns=int(r.skew_ns[i]),
                bracketed=bool(r.bracketed[i]),
                tcp_pose=tuple(r.tcp_pose[i].tolist()),
                tcp_speed=tuple(r.tcp_speed[i].tolist()),
                tcp_force=tuple(r.tcp_force[i].tolist()),
            ),
            pressure_kpa=tuple(batch.pressure_kpa[i].tolist()),
            pressure_zeroed_kpa=tuple(batch.pressure_zeroed_kpa[i].tolist()),
            pressure_zeroed_counts=tuple(batch.pressure_zeroed_counts[i].tolist()),
            temperature_c=tuple(batch.temperature_c[i].tolist()),
        )
        for i in range(len(batch))
    ]


class ListSink:
    """Collects what a SyncLoop emits (`sync`: one `SyncRow` per sample, `batches`: as emitted)."""

    def __init__(self) -> None:
        self.robot: list[Stamped[RobotSample]] = []
        self.frames: list[Stamped[FrameLike]] = []
        self.sync: list[SyncRow] = []
        self.batches: list[SyncBatch] = []
        self.diagnostics: list[tuple[int, list[object]]] = []
        self.wrenches: list[Stamped[WrenchSample]] = []
        self.ticks_ended = 0
        self.finished = False

    def on_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None:
        assert samples, "a sink is never called with nothing"
        self.wrenches.extend(samples)

    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None:
        assert samples, "a sink is never called with nothing"
        self.robot.extend(samples)

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None:
        assert frames and len(frames) == len(compensated)
        self.frames.extend(frames)

    def on_sync_batch(self, batch: SyncBatch) -> None:
        assert len(batch) > 0, "a sink is never called with nothing"
        self.batches.append(batch)
        self.sync.extend(sync_rows(batch))

    def on_diagnostics(self, stamp_ns: int, entries: object) -> None:
        self.diagnostics.append((stamp_ns, list(entries)))  # type: ignore[call-overload]

    def end_tick(self, now_ns: int, *, final: bool = False) -> None:
        self.ticks_ended += 1
        self.finished = self.finished or final
