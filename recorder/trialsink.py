"""TrialSink: writes what the SyncLoop emits into the trial file (a `recorder.sync.SyncSink`).

* `/robot/state`: every robot sample; header stamp = its sample time (controller time mapped
  onto the host clock), log time = its receive time;
* `/takktile/raw`: every frame with raw counts (a replayed legacy frame may have none);
* `/takktile/pressure`: every frame (NaN kPa and °C where they are unknown);
* `/sync/sample`: one per frame, stamped with the frame's receive time;
* `/ft/wrench`: every wrist-sensor reading, raw (when the force source is the FT300);
* `/detector/output`: a live detector's answers (`add_detector_output`, `recorder.sidecar`), in the
  write batch of the tick that received them: header stamp = the window's last sample's, log time
  = the newest sample offered by then (log time minus header stamp is how late the answer came);
* `/diagnostics`: DiagnosticArray of the loop's entries (and the detector's end).

The high-rate messages go through `recorder.encode`'s batch encoders, one call per topic and
*write batch*: the sink keeps what the ticks hand it for `batch_ns` of loop time (50 ms, five live
ticks) and encodes and writes it together, because a live tick has one or two rows and numpy's
cost per call, not per row, would dominate (docs/trial-format.md, Durability, counts the wait).
A replay's ticks are longer than a batch: each is written as it comes. Sync batches still reach
`on_sync_batch` subscribers at once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from recorder import encode
from recorder.handlers import Stamped
from recorder.sources import Compensated, FrameLike, RobotSample
from recorder.sync import DiagnosticEntry, SyncBatch
from recorder.wrench import WrenchSample
from schemas import topics
from schemas.detection import DetectorOutputRows
from schemas.types import message_class
from schemas.writer import TrialWriter

SYNC_MODE_CODES = {"interpolate": 0, "last": 1}
FT_FRAME_ID = "ft300_sensor"
#: How long a live sample waits in the sink before it is encoded and written (loop time).
WRITE_BATCH_NS = 50_000_000


@dataclass
class _Waiting:
    """What the ticks handed over since the last write, per stream."""

    robots: list[Stamped[RobotSample]] = field(default_factory=list)
    frames: list[Stamped[FrameLike]] = field(default_factory=list)
    compensated: list[Compensated] = field(default_factory=list)
    batches: list[SyncBatch] = field(default_factory=list)
    wrenches: list[Stamped[WrenchSample]] = field(default_factory=list)
    answers: list[tuple[DetectorOutputRows, int]] = field(default_factory=list)  # with their log time

    def __bool__(self) -> bool:
        return bool(self.robots or self.frames or self.batches or self.wrenches or self.answers)


class TrialSink:
    """Encodes the loop's output and writes it with a `TrialWriter`, one call per topic and tick."""

    def __init__(
        self,
        writer: TrialWriter,
        *,
        on_sync_batch: Callable[[SyncBatch], None] | None = None,
        batch_ns: int = WRITE_BATCH_NS,
    ) -> None:
        self.writer = writer
        self._on_sync_batch = on_sync_batch
        self.batch_ns = batch_ns
        self._waiting = _Waiting()
        self._since_ns: int | None = None  # the end of the first tick whose data waits
        self._lock = threading.Lock()
        self.counts = {topics.ROBOT_STATE: 0, topics.TAKKTILE_RAW: 0, topics.TAKKTILE_PRESSURE: 0,
                       topics.SYNC_SAMPLE: 0, topics.DIAGNOSTICS: 0, topics.FT_WRENCH: 0}  # fmt: skip

    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None:
        self._waiting.robots.extend(samples)

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None:
        self._waiting.frames.extend(frames)
        self._waiting.compensated.extend(compensated)

    def on_sync_batch(self, batch: SyncBatch) -> None:
        self._waiting.batches.append(batch)
        if self._on_sync_batch is not None:
            self._on_sync_batch(batch)

    def on_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None:
        self._waiting.wrenches.extend(samples)

    def expect_detector_output(self) -> None:
        """A live detector will answer: plan its message layout now (~60 ms), not in a tick."""
        self.counts.setdefault(topics.DETECTOR_OUTPUT, 0)
        self._encode_answers(DetectorOutputRows.concatenate([]))

    def add_detector_output(self, rows: DetectorOutputRows, log_ns: int) -> None:
        """A live detector's answers, written with the tick's batch; `log_ns` is their log time."""
        self._waiting.answers.append((rows, log_ns))

    def end_tick(self, now_ns: int, *, final: bool = False) -> None:
        """Write what waits once it has waited a batch's time (everything when `final`)."""
        if not self._waiting:
            return
        if self._since_ns is None:
            self._since_ns = now_ns
        if final or now_ns - self._since_ns >= self.batch_ns:
            self.flush()

    def flush(self) -> None:
        """Encode and write everything that waits, one writer call per topic."""
        waiting, self._waiting, self._since_ns = self._waiting, _Waiting(), None
        if waiting.robots:
            self._write_robots(waiting.robots)
        if waiting.frames:
            self._write_frames(waiting.frames, waiting.compensated)
        if waiting.batches:
            self._write_sync(waiting.batches)
        if waiting.wrenches:
            self._write_wrenches(waiting.wrenches)
        if waiting.answers:
            self._write_answers(waiting.answers)

    def _write_answers(self, answers: Sequence[tuple[DetectorOutputRows, int]]) -> None:
        rows = DetectorOutputRows.concatenate([r for r, _ in answers])
        log_ns = np.concatenate([np.full(len(r), t, dtype=np.int64) for r, t in answers])
        self._write(topics.DETECTOR_OUTPUT, encode.DETECTOR_OUTPUT, self._encode_answers(rows), log_ns)

    def _encode_answers(self, rows: DetectorOutputRows) -> encode.Rows:
        return encode.detector_output_rows(
            wall_ns=rows.stamp_ns + self._wall_offset_ns(),
            sync_seq=rows.sync_seq,
            probability=rows.probability,
            slip=rows.slip,
            inference_ns=rows.inference_ns,
        )

    def _write_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None:
        values = [s.value for s in samples]
        ints = np.array([(s.seq, s.value.receive_ns, s.value.sample_ns) for s in samples], dtype=np.int64)
        receive_ns = ints[:, 1]
        rows = encode.robot_state_rows(
            wall_ns=ints[:, 2] + self._wall_offset_ns(),
            seq=ints[:, 0],
            controller_time_s=np.array([v.controller_time_s for v in values], dtype=np.float64),
            receive_ns=receive_ns,
            sample_ns=ints[:, 2],
            values=np.array([(*v.tcp_pose, *v.tcp_speed, *v.tcp_force) for v in values], dtype=np.float64),
        )
        self._write(topics.ROBOT_STATE, encode.ROBOT_STATE, rows, receive_ns)

    def _write_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None:
        widths = [
            (len(c.pressure_kpa), len(f.value.pressure_adc)) for f, c in zip(frames, compensated, strict=True)
        ]
        if len(set(widths)) > 1:  # frames of different layouts: one batch per layout
            for width in sorted(set(widths)):
                same = [i for i, w in enumerate(widths) if w == width]
                self._write_frames([frames[i] for i in same], [compensated[i] for i in same])
            return
        ints = np.array([(f.seq, f.receive_ns, f.value.sample_ns) for f in frames], dtype=np.int64)
        seq, receive = ints[:, 0], ints[:, 1]
        wall = ints[:, 2] + self._wall_offset_ns()
        if widths[0][1] > 0:  # a replayed legacy frame may carry zeroed counts only
            counts = np.array(
                [(f.value.pressure_adc, f.value.temperature_adc) for f in frames], dtype=np.int64
            )
            rows = encode.takktile_raw_rows(
                wall_ns=wall,
                seq=seq,
                receive_ns=receive,
                sample_ns=ints[:, 2],
                pressure_adc=counts[:, 0],
                temperature_adc=counts[:, 1],
            )
            self._write(topics.TAKKTILE_RAW, encode.TAKKTILE_RAW, rows, receive)
        values = np.array(
            [(c.pressure_kpa, c.pressure_zeroed_kpa, c.temperature_c) for c in compensated], dtype=np.float64
        )
        rows = encode.takktile_pressure_rows(
            wall_ns=wall,
            seq=seq,
            pressure_kpa=values[:, 0],
            pressure_zeroed_kpa=values[:, 1],
            temperature_c=values[:, 2],
        )
        self._write(topics.TAKKTILE_PRESSURE, encode.TAKKTILE_PRESSURE, rows, receive)

    def _write_sync(self, batches: Sequence[SyncBatch]) -> None:
        batch = SyncBatch.joined(batches)
        r = batch.robot
        rows = encode.sync_sample_rows(
            wall_ns=batch.stamp_ns + self._wall_offset_ns(),
            seq=batch.seq,
            takktile_seq=batch.takktile_seq,
            robot_seq=r.seq,
            stamp_ns=batch.stamp_ns,
            sync_mode=SYNC_MODE_CODES[batch.mode],
            robot_valid=r.valid,
            robot_age_ns=r.age_ns,
            robot_skew_ns=r.skew_ns,
            arrays=(
                batch.pressure_kpa,
                batch.pressure_zeroed_kpa,
                batch.pressure_zeroed_counts,
                batch.temperature_c,
                r.tcp_pose,
                r.tcp_speed,
                r.tcp_force,
            ),
        )
        self._write(topics.SYNC_SAMPLE, encode.SYNC_SAMPLE, rows, batch.stamp_ns)

    def _write_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None:
        """Wrist-sensor readings, raw, each stamped with its receive time."""
        n = len(samples)
        receive = np.fromiter((item.receive_ns for item in samples), dtype=np.int64, count=n)
        rows = encode.ft_wrench_rows(
            wall_ns=receive + self._wall_offset_ns(),
            seq=np.fromiter((item.seq for item in samples), dtype=np.int64, count=n),
            device_seq=np.fromiter((item.value.seq for item in samples), dtype=np.int64, count=n),
            receive_ns=np.fromiter((item.value.receive_ns for item in samples), dtype=np.int64, count=n),
            wrench=np.array([item.value.wrench for item in samples], dtype=np.float64).reshape(n, 6),
            frame_id=FT_FRAME_ID,
        )
        self._write(topics.FT_WRENCH, encode.FT_WRENCH, rows, receive)

    def on_diagnostics(self, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> None:
        self.writer.write(topics.DIAGNOSTICS, diagnostic_array(self.writer, stamp_ns, entries), stamp_ns)
        with self._lock:
            self.counts[topics.DIAGNOSTICS] += 1

    def _wall_offset_ns(self) -> int:
        mono, wall = self.writer.anchor
        return wall - mono

    def _write(
        self, topic: str, typename: str, rows: encode.Rows | Sequence[bytes], stamps_ns: npt.NDArray[np.int64]
    ) -> None:
        self.writer.write_cdr_many(topic, typename, rows, stamps_ns)
        with self._lock:
            self.counts[topic] = self.counts.get(topic, 0) + len(rows)


def diagnostic_array(writer: TrialWriter, stamp_ns: int, entries: Sequence[DiagnosticEntry]) -> object:
    """A diagnostic_msgs/msg/DiagnosticArray of the entries."""
    status_cls = message_class("diagnostic_msgs/msg/DiagnosticStatus")
    kv_cls = message_class("diagnostic_msgs/msg/KeyValue")
    array_cls = message_class("diagnostic_msgs/msg/DiagnosticArray")
    status = [
        status_cls(
            level=e.level,
            name=e.name,
            message=e.message,
            hardware_id="",
            values=[kv_cls(key=k, value=v) for k, v in e.values],
        )
        for e in entries
    ]
    return array_cls(header=writer.header(stamp_ns), status=status)
