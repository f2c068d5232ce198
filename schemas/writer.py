"""TrialWriter: the one place that writes trial files (MCAP, profile ros2, ros2msg + cdr, zstd).

Durability: data goes to `NAME.mcap.partial`, the open chunk is flushed at least every
`flush_interval_s` (on the next write, and by a background timer, woken at the moment the flush
falls due, when writes pause), and the file is renamed to `NAME.mcap` only after a clean finish. A
killed writer loses at most one flush interval of writes; `schemas.recover` turns the `.partial`
into a valid, indexed file.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, Self, cast

import numpy as np
import numpy.typing as npt

from schemas.errors import SchemaMismatchError, TrialError, TrialExistsError
from schemas.files import create_new, exists
from schemas.mcapwrite import Compression, McapWriter
from schemas.metadata import (
    Calibration,
    MetadataRecord,
    RigInfo,
    SoftwareInfo,
    TimingReport,
    TrialInfo,
)
from schemas.topics import TOPIC_TYPES
from schemas.types import message_class, schema_text, serialize

log = logging.getLogger(__name__)

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
PARTIAL_SUFFIX = ".partial"
LIBRARY = "slipkit"
TIMER_MIN_WAIT_S = 0.001  # the flush timer never spins faster than this


@dataclass(frozen=True, kw_only=True)
class WriterConfig:
    """How a trial file is written."""

    # A killed recorder loses what is not flushed: up to one interval, plus what waits upstream
    # (one sync-loop tick, at most `SyncConfig.max_wait_ns` for a robot bracket, the trial sink's
    # 50 ms write batch: ~100 ms) and any scheduling delay on a loaded machine. 0.2 s keeps the
    # worst case well inside the 0.5 s promise (docs/trial-format.md, measured by
    # bench/durability.py); the price, against 0.5 s: ~9 % larger files (smaller zstd chunks)
    # and ~0.05 % of a core more write CPU.
    flush_interval_s: float = 0.2
    chunk_size: int = 1024 * 1024
    compression: str = "zstd"  # "zstd", "lz4" or "none"
    fsync: bool = False  # fsync on every flush: only power loss needs it

    def __post_init__(self) -> None:
        if not 0.01 <= self.flush_interval_s <= 0.5:
            raise ValueError(f"flush_interval_s must be within 0.01..0.5 s, got {self.flush_interval_s}")
        if self.chunk_size < 1024:
            raise ValueError(f"chunk_size must be >= 1024 bytes, got {self.chunk_size}")
        if self.compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression must be zstd, lz4 or none, got {self.compression!r}")


def partial_path(path: Path) -> Path:
    """The in-progress name of a trial file."""
    return path.with_name(path.name + PARTIAL_SUFFIX)


class TrialWriter:
    """Writes one trial. Use as a context manager; thread-safe.

    `stamp_ns` arguments are host `time.monotonic_ns()` values; the MCAP log time is the wall
    clock anchored once at start, so a clock step mid-trial cannot reorder data.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        trial: TrialInfo,
        rig: RigInfo | None = None,
        calibration: Calibration | None = None,
        software: SoftwareInfo | None = None,
        records: Sequence[MetadataRecord] = (),
        config: WriterConfig | None = None,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
        wall_ns: Callable[[], int] = time.time_ns,
    ) -> None:
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise TrialError(f"trial files end in .mcap, got {self.path.name}")
        self.partial = partial_path(self.path)
        self.config = config or WriterConfig()
        # `records`: further records written at start (the `contact` record, issue 14)
        self._records: list[MetadataRecord] = [r for r in (trial, rig, calibration, software) if r]
        self._records += records
        names = [r.record_name for r in self._records]
        if len(set(names)) != len(names):
            raise TrialError(f"metadata records must have distinct names, got {names}")
        self._monotonic_ns = monotonic_ns
        self._wall_ns = wall_ns
        self._lock = threading.RLock()
        self._file: BinaryIO | None = None
        self._writer: McapWriter | None = None
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence: dict[int, int] = {}
        self._timing: TimingReport | None = None
        self._anchor_mono_ns = 0
        self._anchor_wall_ns = 0
        self._last_flush_ns = 0
        self._dirty = False
        self._failed: BaseException | None = None
        self._stop_timer = threading.Event()
        self._timer: threading.Thread | None = None
        self.messages_written = 0

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> Self:
        """Create the `.partial` file and write the header and metadata."""
        if exists(self.path):
            raise TrialExistsError(f"{self.path} already exists; refusing to overwrite a trial")
        if self.partial.is_symlink():
            raise TrialExistsError(f"{self.partial} is a symbolic link; refusing to write through it")
        if exists(self.partial):
            raise TrialExistsError(
                f"{self.partial} exists (an interrupted recording?); recover it with "
                f"`slipkit recover {self.partial}` or move it away"
            )
        if not self.path.parent.is_dir():
            raise TrialError(f"output directory {self.path.parent} does not exist")
        try:
            # exclusive and no-follow: a symlink planted at NAME.mcap.partial is refused, not followed
            self._file = create_new(self.partial, "move it away")
            self._writer = McapWriter(
                self._file,
                chunk_size=self.config.chunk_size,
                compression=cast(Compression, self.config.compression),
            )
            self._writer.start(profile=PROFILE, library=LIBRARY)
            self._anchor_mono_ns = self._monotonic_ns()
            self._anchor_wall_ns = self._wall_ns()
            for record in self._records:
                self._writer.add_metadata(record.record_name, record.to_record())
            self._flush_locked()
        except OSError as exc:
            self._close_file()
            raise TrialError(f"cannot write {self.partial}: {exc.strerror or exc}") from exc
        self._timer = threading.Thread(target=self._flush_timer, name="trial-flush", daemon=True)
        self._timer.start()
        return self

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Even when the block raised (Ctrl-C, a device error) the data so far is worth a valid
        # file; only a writer that itself failed (disk full) leaves its .partial for recovery.
        if self._writer is None:
            return
        if self._failed is not None:
            self.abort()
            return
        self.finish()

    def finish(self) -> Path:
        """Write the timing record and the summary, close, rename `.partial` → `.mcap`."""
        with self._lock:
            writer = self._require_open()
            self._stop_timer.set()
            try:
                if self._timing is not None:
                    writer.add_metadata(self._timing.record_name, self._timing.to_record())
                writer.finish()
                assert self._file is not None
                self._file.flush()
                os.fsync(self._file.fileno())
            except OSError as exc:
                self._failed = exc
                self._close_file()
                raise TrialError(
                    f"could not finish {self.partial}: {exc.strerror or exc}; "
                    f"the data written so far is recoverable with `slipkit recover`"
                ) from exc
            self._close_file()
        try:
            # link + unlink never replaces a file that appeared meanwhile.
            os.link(self.partial, self.path)
            os.unlink(self.partial)
        except FileExistsError as exc:
            raise TrialExistsError(
                f"{self.path} appeared while recording; data kept in {self.partial}"
            ) from exc
        log.info("finished %s (%d messages)", self.path, self.messages_written)
        return self.path

    def abort(self) -> Path:
        """Stop writing without finishing: the `.partial` stays on disk, recoverable."""
        with self._lock:
            self._stop_timer.set()
            if self._writer is not None and self._failed is None:
                try:
                    self._writer.flush()
                except OSError as exc:
                    log.warning("final flush of %s failed: %s", self.partial, exc)
            self._close_file()
        return self.partial

    def _close_file(self) -> None:
        self._stop_timer.set()
        if self._file is not None:
            try:
                self._file.close()
            except OSError as exc:  # after a failed write, expected: the same error, said once
                (log.debug if self._failed is not None else log.warning)(
                    "closing %s failed: %s", self.partial, exc
                )
        self._file = None
        self._writer = None

    # -- time ------------------------------------------------------------------------------
    def wall_ns(self, mono_ns: int) -> int:
        """The wall-clock time (MCAP log time) of a host monotonic time."""
        return self._anchor_wall_ns + (mono_ns - self._anchor_mono_ns)

    def header(self, mono_ns: int, frame_id: str = "") -> Any:
        """A std_msgs/Header stamped with the wall-anchored time of `mono_ns`."""
        wall = self.wall_ns(mono_ns)
        time_cls = message_class("builtin_interfaces/msg/Time")
        header_cls = message_class("std_msgs/msg/Header")
        return header_cls(
            stamp=time_cls(sec=wall // 1_000_000_000, nanosec=wall % 1_000_000_000),
            frame_id=frame_id,
        )

    @property
    def anchor(self) -> tuple[int, int]:
        """(monotonic ns, wall ns) at the start of the trial."""
        return self._anchor_mono_ns, self._anchor_wall_ns

    # -- writing ---------------------------------------------------------------------------
    def register_topic(self, topic: str, typename: str) -> None:
        """Declare a topic outside `schemas.topics` (one type per topic)."""
        with self._lock:
            self._channel(topic, typename)

    def write(self, topic: str, message: object, stamp_ns: int) -> None:
        """Serialize and write one message; `stamp_ns` is its host monotonic time."""
        typename = getattr(message, "__msgtype__", None)
        if not isinstance(typename, str):
            raise SchemaMismatchError(f"{topic}: {type(message).__name__} is not a typestore message")
        self.write_cdr_many(topic, typename, [serialize(message, typename)], [stamp_ns])

    def write_cdr_many(
        self,
        topic: str,
        typename: str,
        payloads: npt.NDArray[np.uint8] | Sequence[bytes],
        stamps_ns: npt.NDArray[np.int64] | Sequence[int],
    ) -> None:
        """Write serialized messages of one topic in one call (an (N, size) uint8 array or N bytes;
        the fast path for the fixed-layout encoders); `stamps_ns` are host monotonic times."""
        offset = self._anchor_wall_ns - self._anchor_mono_ns
        if isinstance(stamps_ns, np.ndarray):
            log_times: npt.NDArray[np.int64] | list[int] = stamps_ns.astype(np.int64) + offset
        else:  # a few stamps (one message): plain ints, no numpy calls
            log_times = [int(t) + offset for t in stamps_ns]
        n = len(log_times)
        if n == 0:
            return
        with self._lock:
            writer = self._require_open()
            channel_id = self._channel(topic, typename)
            sequence = self._sequence[channel_id]
            self._sequence[channel_id] = sequence + n
            try:
                writer.add_messages(
                    channel_id, first_sequence=sequence, log_times=log_times, payloads=payloads
                )
                self._wrote(n)
            except OSError as exc:
                self._fail(exc)

    def _wrote(self, n: int) -> None:
        self.messages_written += n
        self._dirty = True
        if self._monotonic_ns() - self._last_flush_ns >= self.config.flush_interval_s * 1e9:
            self._flush_locked()

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS now."""
        with self._lock:
            self._require_open()
            try:
                self._flush_locked()
            except OSError as exc:
                self._fail(exc)

    def set_timing(self, timing: TimingReport) -> None:
        """The timing report to write at finish."""
        with self._lock:
            self._timing = timing

    # -- internals -------------------------------------------------------------------------
    def _require_open(self) -> McapWriter:
        if self._failed is not None:
            raise TrialError(f"writing {self.partial} failed earlier: {self._failed}")
        if self._writer is None:
            raise TrialError(f"{self.path.name} is not open for writing")
        return self._writer

    def _fail(self, exc: OSError) -> None:
        self._failed = exc
        reason = "the disk is full" if exc.errno == 28 else (exc.strerror or str(exc))
        raise TrialError(
            f"writing {self.partial} failed: {reason}; the data up to the failure is recoverable "
            f"with `slipkit recover {self.partial}`"
        ) from exc

    def _channel(self, topic: str, typename: str) -> int:
        known = self._channels.get(topic)
        if known is not None:
            if known[1] != typename:
                raise SchemaMismatchError(f"{topic} carries {known[1]}; refusing a second type {typename}")
            return known[0]
        expected = TOPIC_TYPES.get(topic)
        if expected is not None and expected != typename:
            raise SchemaMismatchError(f"{topic} must carry {expected}, got {typename}")
        writer = self._require_open()
        schema_id = writer.register_schema(typename, SCHEMA_ENCODING, schema_text(typename).encode())
        channel_id: int = writer.register_channel(topic, MESSAGE_ENCODING, schema_id)
        self._channels[topic] = (channel_id, typename)
        self._sequence[channel_id] = 0
        return channel_id

    def _flush_locked(self) -> None:
        assert self._writer is not None and self._file is not None
        self._writer.flush()
        if self.config.fsync:
            os.fsync(self._file.fileno())
        self._last_flush_ns = self._monotonic_ns()
        self._dirty = False

    def _flush_timer(self) -> None:
        """Flush when writes pause. It sleeps until the next flush falls due (not a fixed poll,
        whose period would add to the worst-case loss); once that moment has passed, the next
        write flushes by itself, so a clean writer only needs a look once per interval."""
        interval_s = self.config.flush_interval_s
        wait_s = interval_s
        while not self._stop_timer.wait(wait_s):
            with self._lock:
                if self._writer is None or self._failed is not None:
                    return
                now = self._monotonic_ns()
                if self._dirty and now - self._last_flush_ns >= interval_s * 1e9:
                    try:
                        self._flush_locked()
                    except OSError as exc:
                        self._failed = exc
                        log.error("flushing %s failed: %s", self.partial, exc)
                        return
                due_s = (self._last_flush_ns - now) / 1e9 + interval_s
            # past due and clean: the next write flushes by itself, nothing to wake up for
            wait_s = min(interval_s, max(TIMER_MIN_WAIT_S, due_s)) if due_s > 0 else interval_s
