"""TrialSink: writes what the SyncLoop emits into the trial file (a `recorder.sync.SyncSink`).

* `/robot/state`: every robot sample; header stamp = its sample time (controller time mapped
  onto the host clock), log time = its receive time;
* `/takktile/raw`: every frame with raw counts (a replayed legacy frame may have none);
* `/takktile/pressure`: every frame (NaN kPa and °C where they are unknown);
* `/sync/sample`: one per frame, stamped with the frame's receive time;
* `/ft/wrench`: every wrist-sensor reading, raw (when the force source is the FT300);
* `/detector/output`: a live detector's answers (`recorder.sidecar`), written in the tick they are
  drained: header stamp = the window's last sample's, log time = the newest sample offered then
  (log time minus header stamp is how late the answer came, on the samples' clock);
* `/diagnostics`: DiagnosticArray of the loop's entries (and the detector's end).

The high-rate messages go through `recorder.encode`'s batch encoders (byte-identical, several
times faster), one call per topic and tick: a live tick writes one or two rows of each.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from recorder import encode
from recorder.handlers import Stamped
from recorder.sidecar import SideFeed
from recorder.sources import Compensated, FrameLike, RobotSample
from recorder.sync import DiagnosticEntry, SyncBatch
from recorder.wrench import WrenchSample
from schemas import topics
from schemas.detection import DetectorOutputRows
from schemas.types import message_class
from schemas.writer import TrialWriter

SYNC_MODE_CODES = {"interpolate": 0, "last": 1}
_NO_ANSWERS = DetectorOutputRows.concatenate([])
FT_FRAME_ID = "ft300_sensor"


class TrialSink:
    """Encodes the loop's output and writes it with a `TrialWriter`, one call per topic and tick."""

    def __init__(
        self,
        writer: TrialWriter,
        *,
        on_sync_batch: Callable[[SyncBatch], None] | None = None,
        side: SideFeed | None = None,
        on_detector_output: Callable[[DetectorOutputRows], None] | None = None,
    ) -> None:
        self.writer = writer
        self._on_sync_batch = on_sync_batch
        self._side = side
        self._on_detector_output = on_detector_output
        self._lock = threading.Lock()
        self.counts = {topics.ROBOT_STATE: 0, topics.TAKKTILE_RAW: 0, topics.TAKKTILE_PRESSURE: 0,
                       topics.SYNC_SAMPLE: 0, topics.DIAGNOSTICS: 0, topics.FT_WRENCH: 0}  # fmt: skip
        if side is not None:
            self.counts[topics.DETECTOR_OUTPUT] = 0
            self._encode_detector_output(_NO_ANSWERS)  # its layout now (~60 ms), not in a tick

    def on_robots(self, samples: Sequence[Stamped[RobotSample]]) -> None:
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

    def on_frames(self, frames: Sequence[Stamped[FrameLike]], compensated: Sequence[Compensated]) -> None:
        widths = [
            (len(c.pressure_kpa), len(f.value.pressure_adc)) for f, c in zip(frames, compensated, strict=True)
        ]
        if len(set(widths)) > 1:  # frames of different layouts: one batch per layout
            for width in sorted(set(widths)):
                same = [i for i, w in enumerate(widths) if w == width]
                self.on_frames([frames[i] for i in same], [compensated[i] for i in same])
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

    def on_sync_batch(self, batch: SyncBatch) -> None:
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
        if self._on_sync_batch is not None:
            self._on_sync_batch(batch)
        if self._side is not None:
            self._detector_output(*self._side.tick(batch))

    def finish_side(self, timeout_s: float, now_ns: int) -> None:
        """The trial ends: the side consumer's last answers and its summary (`timeout_s` at most);
        `now_ns` stamps them when no sample was ever offered."""
        if self._side is not None:
            self._side.last_stamp_ns = self._side.last_stamp_ns or now_ns
            self._detector_output(*self._side.finish(timeout_s))

    def _detector_output(self, rows: DetectorOutputRows | None, entries: Sequence[DiagnosticEntry]) -> None:
        assert self._side is not None
        stamp = self._side.last_stamp_ns
        if rows is not None and len(rows):
            encoded = self._encode_detector_output(rows)
            log_ns = np.full(len(rows), stamp, dtype=np.int64)
            self._write(topics.DETECTOR_OUTPUT, encode.DETECTOR_OUTPUT, encoded, log_ns)
            if self._on_detector_output is not None:
                self._on_detector_output(rows)
        if entries:
            self.on_diagnostics(stamp, entries)

    def _encode_detector_output(self, rows: DetectorOutputRows) -> encode.Rows:
        return encode.detector_output_rows(
            wall_ns=rows.stamp_ns + self._wall_offset_ns(),
            sync_seq=rows.sync_seq,
            probability=rows.probability,
            slip=rows.slip,
            inference_ns=rows.inference_ns,
        )

    def on_wrenches(self, samples: Sequence[Stamped[WrenchSample]]) -> None:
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
            self.counts[topic] += len(rows)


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
