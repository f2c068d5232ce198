"""The firmware of an emulated TakkTile board (docs/hardware.md §1): vendor requests, sampling timer, pipe.

It behaves as TakkTile-usb's XMEGA firmware does (docs/takktile-firmware.md, with the source
line of each behaviour); `BoardConfig` can switch each quirk off for a test that needs it:

* START (0xC7, wIndex ≠ 0) starts a conversion and the timer. When the counter reaches the
  compare value CCA (`CCA * 8 us` later) the interrupt reads every alive sensor
  (`sensor_read_ns` each), flushes the frame to the IN pipe and *waits there until the host has
  taken it*; only then does it start the next conversion and restart the counter. So at most
  one frame is ever waiting, a host that does not read loses the frames the board would have
  made meanwhile, and each frame holds the pressure of the conversion started when the previous
  frame went, about one period before it is sent (`hold_one_frame`, `convert_ahead`).
* The counter's top is 1 << 15: a compare value above it never matches, no frame ever comes.
* A sensor that stops answering (NACK) hangs the read loop for good: the stream stops, control
  requests are still answered, and only a power cycle (unplug) brings frames back.
* Coefficients sit at the uint8 offset 40*row + 8*column (§4); INFO strings end in NUL; the
  serial number is the chip's production signature; vendor requests are acted on whatever
  their direction.

One producer thread per streaming board keeps the timing on absolute deadlines; every frame's
true sample time is kept (`frame_truth()`) so tests can measure the host's stamps against it.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Final, TypeVar

import numpy as np
import numpy.typing as npt

from sim.takktile_chips import SensorBank, alive_sensors
from sim.takktile_config import TIMER_TICK_NS, BoardConfig
from sim.takktile_descriptors import MAX_PACKET_BYTES, usb_error
from sim.takktile_sources import PressureSource, SampleLike, TimedPressureSource

_T = TypeVar("_T")

__all__ = [
    "TIMER_TICK_NS",
    "BoardConfig",
    "EmulatedBoard",
    "FrameTruth",
    "VendorRequest",
    "packets",
    "true_sample_times",
]

log = logging.getLogger(__name__)

SCAN_WAIT_S: Final = 0.005  # 0x5C and 0x6C re-scan the bus and wait 5 ms
TRUTH_FRAMES: Final = 360_000  # ground truth kept for the last hour at 100 Hz
# A waiting reader builds the held frame this long before it is due and sleeps the rest (the
# board has it complete at its due time; building it then would add the emulator's own cost).
PREPARE_NS: Final = 400_000


class VendorRequest(IntEnum):
    """bRequest of the firmware's vendor requests."""

    INFO = 0x00
    SCAN = 0x5C
    GET_CALIBRATION = 0x6C
    CONFIGURE_TIMER = 0xC7


@dataclass(slots=True)
class FrameTruth:
    """What the emulator knows of one frame it produced (host monotonic clock)."""

    number: int  # frames produced since the board powered up, from 0
    sample_ns: int  # when its sensors sampled: the start of the conversion it holds
    ready_ns: int  # when the whole frame was in the IN pipe
    source_stamp_ns: int  # the world's own stamp of the pressures it holds (-1: none)
    taken_ns: int = -1  # when the host took its last byte (-1: not yet)


def true_sample_times(truth: Sequence[FrameTruth], receive_ns: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """The true sample time of each frame the host received at `receive_ns`: the frame it took
    last before then (it takes the next only when it reads again)."""
    taken = [f for f in truth if f.taken_ns >= 0]
    taken_ns = np.array([f.taken_ns for f in taken], dtype=np.int64)
    sampled = np.array([f.sample_ns for f in taken], dtype=np.int64)
    out: npt.NDArray[np.int64] = sampled[np.searchsorted(taken_ns, np.asarray(receive_ns), side="right") - 1]
    return out


def packets(frame: bytes) -> int:
    """64-byte pipe buffers a frame takes; a frame of whole packets also ends with a ZLP."""
    return len(frame) // MAX_PACKET_BYTES + 1


class EmulatedBoard:
    """One board's firmware state. The backend calls the host-side methods with the generation
    of the handle it holds: a handle from before an unplug stays dead after the replug."""

    def __init__(self, config: BoardConfig, source: PressureSource, address: Callable[[], int]) -> None:
        self.config = config
        self._source = source
        self._timed_source = source if isinstance(source, TimedPressureSource) else None
        self._next_address = address
        self.address = address()
        self._serial = config.board_serial
        self.bank = SensorBank(
            alive=alive_sensors(config.alive_map),
            serial=self._serial,
            seed=config.seed,
            fed_rows=config.fed_rows,
            ambient_kpa=config.ambient_kpa,
            noise_counts=config.noise_counts,
            temperature_noise_counts=config.temperature_noise_counts,
            coefficient_bytes=config.coefficient_bytes,
        )
        self.configuration = 1  # the OS configures a device when it enumerates
        self.kernel_driver_active = config.kernel_driver_active
        self._cond = threading.Condition()
        self._pipe: deque[bytes] = deque()
        self._pipe_packets = 0
        self._session = 0  # bumped by start/stop/unplug/close: stale producer threads exit
        self._streaming = False
        self._period_ns = 0
        self._plugged = True
        self._generation = 0
        self._stall_until_ns = 0
        self._stall_from_ns = 0
        self._ready_ns = 0  # when the newest frame in the pipe was complete
        self._cca = 0
        self._frames_produced = 0
        self._taken_count = 0  # frames read out completely, or dropped by a pipe reset
        self._last_sample: SampleLike | None = None
        self._source_failing = False
        self._failed: dict[tuple[int, int], int] = dict.fromkeys(config.failed_sensors, 0)  # since
        self._set_bitmap(tuple(config.alive_map))  # the power-up scan saw every sensor alive
        self._hung = False
        self._conversion: tuple[int, SampleLike | None] | None = None  # started, not yet read
        self._truth: deque[FrameTruth] = deque(maxlen=TRUTH_FRAMES)
        # CPU the emulation spends in the host's threads (frames are made in its reads), so a
        # benchmark can tell the recorder's cost from the emulated hardware's.
        self.emulation_cpu_ns = 0

    # --- state seen by tests and the backend ---------------------------------------------------

    @property
    def serial(self) -> str:
        return self._serial

    @property
    def plugged(self) -> bool:
        return self._plugged

    @property
    def generation(self) -> int:
        return self._generation

    @property
    def streaming(self) -> bool:
        return self._streaming

    @property
    def hung(self) -> bool:
        """The read loop is stuck on a NACKing sensor: no frame until a power cycle."""
        return self._settled(lambda: self._hung)

    @property
    def bitmap(self) -> tuple[int, ...]:
        """The alive map of the last scan: the sensors every frame reads."""
        return self._bitmap

    @property
    def period_ns(self) -> int:
        """The frame period the last START set (0 before any)."""
        return self._period_ns

    @property
    def frames_produced(self) -> int:
        return self._settled(lambda: self._frames_produced)

    @property
    def queued_frames(self) -> int:
        return self._settled(lambda: len(self._pipe))

    def frame_truth(self) -> list[FrameTruth]:
        """Every frame produced since power-up (the newest TRUTH_FRAMES), oldest first."""
        return self._settled(lambda: [dataclasses.replace(t) for t in self._truth])

    def _settled(self, read: Callable[[], _T]) -> _T:
        """`read()` of the state brought up to now, under the lock."""
        with self._cond:
            self._settle()
            return read()

    def _settle(self) -> None:
        """Bring the lazily run interrupt up to now (the board does it on its own clock)."""
        if self._pipe:
            return
        now = time.monotonic_ns()
        ready = self._held_frame_ready(now)
        if ready is not None and ready <= now:
            self._make_held_frame(ready)

    def frame_period_ns(self, cca: int) -> int:
        return cca * TIMER_TICK_NS + self._read_ns()

    def _read_ns(self) -> int:
        return self._n_reads * self.config.sensor_read_ns

    def _set_bitmap(self, bitmap: tuple[int, ...]) -> None:
        """What the last scan found alive: the sensors every frame reads."""
        self._bitmap = bitmap
        cells = alive_sensors(bitmap)
        self._reads = self.bank.mask(cells)
        self._read_cells = frozenset(cells)
        self._n_reads = len(cells)

    def _timer_fires(self, cca: int) -> bool:
        top = self.config.timer_top
        return top is None or cca <= top

    # --- faults ------------------------------------------------------------------------------

    def unplug(self) -> None:
        """Pull the cable: every I/O raises ENODEV and the board leaves the bus."""
        with self._cond:
            self._plugged = False
            self._halt()
        log.info("emulated TakkTile %s unplugged", self.serial)

    def replug(self) -> None:
        """Plug it back: a new address and generation, not streaming, as after power-up (a hung
        read loop is over; a sensor that still fails is not alive in the power-up scan)."""
        with self._cond:
            if self._plugged:
                return
            self._plugged = True
            self._generation += 1
            self.address = self._next_address()
            self.configuration = 1
            self.kernel_driver_active = self.config.kernel_driver_active
            self._hung = False
            self._stall_from_ns = self._stall_until_ns = 0
            self._set_bitmap(self._scan())
        log.info("emulated TakkTile %s replugged at address %d", self.serial, self.address)

    def stall(self, seconds: float) -> None:
        """Hold the I2C bus for `seconds`: a frame not yet being read is read only after it."""
        with self._cond:
            self._stall_from_ns = time.monotonic_ns()
            self._stall_until_ns = self._stall_from_ns + int(seconds * 1e9)
            self._cond.notify_all()

    def fail_sensor(self, row: int, column: int) -> None:
        """The sensor at (row, column) stops answering from now on."""
        if (row, column) not in self.bank.alive:
            raise ValueError(f"no alive sensor at row {row}, column {column}")
        with self._cond:
            self._failed.setdefault((row, column), time.monotonic_ns())

    def close(self) -> None:
        """Stop the producer thread (the backend calls this when it is finalised)."""
        with self._cond:
            self._halt()

    def _halt(self) -> None:
        self._taken_count = self._frames_produced  # a reset pipe drops what it held
        self._session += 1
        self._streaming = False
        self._conversion = None
        self._pipe.clear()
        self._pipe_packets = 0
        self._cond.notify_all()

    # --- host side -----------------------------------------------------------------------------

    def check(self, generation: int) -> None:
        """Raise ENODEV unless the board is plugged and `generation` is current."""
        if not self._plugged or generation != self._generation:
            raise usb_error("no_device")

    def vendor_in(self, generation: int, request: int, value: int, index: int) -> bytes:
        """The reply to a vendor request; unknown requests STALL (EPIPE)."""
        self.check(generation)
        if request == VendorRequest.INFO and index in (0, 1):
            text = self.config.hardware_version if index == 0 else self.config.firmware_version
            return text.encode("ascii") + b"\x00"  # sizeof() of a C string counts its NUL
        if request == VendorRequest.SCAN:
            with self._cond:
                self._set_bitmap(self._scan())
                bitmap = self._bitmap
            time.sleep(SCAN_WAIT_S)
            return bytes(bitmap)
        if request == VendorRequest.GET_CALIBRATION:
            time.sleep(SCAN_WAIT_S)
            bug = self.config.coefficient_buffer_bug
            row, column = index & 0xFF, value & 0xFF
            return self.bank.coefficients_at(row, column, buffer_bug=bug, cells=alive_sensors(self._bitmap))
        if request == VendorRequest.CONFIGURE_TIMER:
            return b"\x01" if self._configure_timer(generation, value, index) else b"\x00"
        raise usb_error("pipe")

    def _scan(self) -> tuple[int, ...]:
        """The alive bitmap a bus scan finds now: a NACKing sensor is not alive (unless this
        firmware sends zeros for failed reads, which never rescans its cells away)."""
        if not self.config.failed_sensor_hangs:
            return tuple(self.config.alive_map)
        bitmap = list(self.config.alive_map)
        for r, c in list(self._failed):
            bitmap[r] &= ~(1 << c)
        return tuple(bitmap)

    def _configure_timer(self, generation: int, cca: int, index: int) -> bool:
        with self._cond:
            self.check(generation)
            self._halt()  # both start and stop reset the IN pipe
            if index == 0:
                return False
            self._streaming = True
            self._cca = cca
            self._period_ns = self.frame_period_ns(cca)
            session = self._session
            if self.config.hold_one_frame:  # frames are made when the host asks (see read())
                started = time.monotonic_ns()
                self._conversion = (started, self._read_source(started))
                return True
        threading.Thread(
            target=self._produce_queued, args=(session, cca), name=f"takktile-sim-{self.serial}", daemon=True
        ).start()
        return True

    def read(self, generation: int, size: int, timeout_ms: int) -> bytes:
        """One bulk IN transfer of up to `size` bytes: the oldest frame in the pipe."""
        asked_ns = time.monotonic_ns()
        deadline = None if timeout_ms == 0 else asked_ns + timeout_ms * 1_000_000
        with self._cond:
            while True:
                self.check(generation)
                if self._pipe:
                    # A waiting host takes a frame the moment it is ready (the emulator's own
                    # wake-up latency is not the board's); a late one when it asks.
                    return self._pop(size, max(asked_ns, self._ready_ns))
                now = time.monotonic_ns()
                ready = self._held_frame_ready(now)
                if ready is not None and ready - now <= PREPARE_NS and self._conversion is not None:
                    if deadline is not None and deadline < ready:
                        raise usb_error("timeout")
                    frame = self._frame(self._conversion[1]) if self.config.convert_ahead else None
                    rest_ns = ready - time.monotonic_ns()
                    if rest_ns > 0:
                        time.sleep(rest_ns / 1e9)  # short, and the board's due time is exact
                    self._make_held_frame(ready, frame)
                    continue
                due = None if ready is None else ready - PREPARE_NS
                wake = deadline if due is None else due if deadline is None else min(due, deadline)
                if wake is not None and wake <= now:
                    raise usb_error("timeout")
                self._cond.wait(None if wake is None else (wake - now) / 1e9)

    def _pop(self, size: int, taken_ns: int) -> bytes:
        frame = self._pipe.popleft()
        self._pipe_packets -= packets(frame)
        self._cond.notify_all()
        if len(frame) > size:
            if size % MAX_PACKET_BYTES:
                raise usb_error("overflow")  # the device sent more than the buffer had room for
            rest = frame[size:]  # libusb stops at a full buffer; the rest waits for the next read
            self._pipe.appendleft(rest)
            self._pipe_packets += packets(rest)
            return frame[:size]
        if not self._pipe:
            self._mark_taken(taken_ns)
            if self.config.hold_one_frame and self._streaming:
                # The interrupt leaves its wait for the host: the next conversion starts.
                self._conversion = (taken_ns, self._read_source(taken_ns))
        return frame

    def _mark_taken(self, taken_ns: int) -> None:
        """The oldest frame not yet taken has now been read out completely (frames go in order;
        the newest are at the end of the deque, where indexing it is cheap)."""
        number, self._taken_count = self._taken_count, self._taken_count + 1
        if self._truth:
            at = number - self._truth[0].number
            if 0 <= at < len(self._truth):
                self._truth[at].taken_ns = taken_ns

    # --- the sampling timer --------------------------------------------------------------------

    def _held_frame_ready(self, now_ns: int) -> int | None:
        """When the frame of the running conversion is (or will be) in the pipe; None if it
        never will: not streaming, the timer never fires, or the read loop hangs."""
        if not (self.config.hold_one_frame and self._streaming) or self._conversion is None:
            return None
        if self._hung or not self._timer_fires(self._cca):
            return None
        isr_ns = self._conversion[0] + self._cca * TIMER_TICK_NS
        if self._stall_from_ns <= isr_ns < self._stall_until_ns:
            isr_ns = self._stall_until_ns  # the bus is held: the interrupt cannot read yet
        if isr_ns <= now_ns and self._meets_failed_sensor(isr_ns):
            self._hung = True
            log.warning("emulated TakkTile %s: a sensor NACKs, the read loop hangs", self.serial)
            return None
        return isr_ns + self._read_ns()

    def _meets_failed_sensor(self, isr_ns: int) -> bool:
        if not self.config.failed_sensor_hangs:
            return False
        return any(rc in self._read_cells and since <= isr_ns for rc, since in self._failed.items())

    def _make_held_frame(self, ready_ns: int, frame: bytes | None = None) -> None:
        """The firmware's interrupt, done lazily when the host asks: the frame of the running
        conversion (`frame` if already built) goes into the pipe, with the board's times."""
        assert self._conversion is not None
        conversion_ns, sample = self._conversion
        self._conversion = None
        if not self.config.convert_ahead:
            conversion_ns = time.monotonic_ns()
            sample = self._read_source(conversion_ns)
        self._append(self._frame(sample) if frame is None else frame, conversion_ns, ready_ns, sample)

    def _produce_queued(self, session: int, cca: int) -> None:
        """A kinder firmware: frames on the timer whether or not the host reads, queued in the
        pipe until it is full, each sampled when it is read out of the sensors."""
        due_ns = time.monotonic_ns() + self.frame_period_ns(cca)
        while True:
            with self._cond:
                if self._hung or not self._timer_fires(cca):
                    self._wait_session_end(session)
                    return
                start_ns = self._wait_due(session, due_ns)
                if start_ns is None:
                    return
                if self._meets_failed_sensor(start_ns):
                    self._hung = True
                    self._wait_session_end(session)
                    return
            sample = self._read_source(start_ns)
            frame = self._frame(sample)
            with self._cond:
                blocked = self._push(session, frame)
                if blocked is None:
                    return
                self._append_truth(start_ns, time.monotonic_ns(), sample)
            # The timer restarts when the ISR ends: on time, or when the full pipe let go.
            due_ns = max(start_ns, blocked) + self.frame_period_ns(cca)

    def _wait_session_end(self, session: int) -> None:
        while self._session == session:
            self._cond.wait()

    def _wait_due(self, session: int, due_ns: int) -> int | None:
        while self._session == session:
            start_ns = max(due_ns, self._stall_until_ns)
            now = time.monotonic_ns()
            if now >= start_ns:
                return start_ns
            self._cond.wait((start_ns - now) / 1e9)
        return None

    def _read_source(self, conversion_ns: int) -> SampleLike | None:
        """The sensors' input now; a failing source (the world went away, a bad sample) leaves
        the board reading what it last could, as a real board keeps streaming regardless."""
        started = time.thread_time_ns()
        try:
            return self._read_source_now(conversion_ns)
        finally:
            self.emulation_cpu_ns += time.thread_time_ns() - started

    def _read_source_now(self, conversion_ns: int) -> SampleLike | None:
        try:
            # A source that knows its past (a replay) is asked for the conversion's own time: the
            # emulator may run it a little late; a live world is asked for its latest state.
            timed = self._timed_source
            sample = timed.at(conversion_ns) if timed is not None else self._source.latest()
            if sample is not None:
                self.bank.true_pressures_kpa(sample)  # reject a malformed sample here
        except Exception as exc:
            if not self._source_failing:
                log.warning("emulated TakkTile %s: pressure source failed: %s", self.serial, exc)
            self._source_failing = True
            return self._last_sample
        self._source_failing = False
        if sample is not None:
            self._last_sample = sample
            return sample
        return self._last_sample

    def _frame(self, sample: SampleLike | None) -> bytes:
        started = time.thread_time_ns()
        bank = self.bank
        zeros = None if self.config.failed_sensor_hangs or not self._failed else bank.mask(list(self._failed))
        frame = bank.frame(sample, read=self._reads, zeros=zeros) + bytes(self.config.frame_extra_bytes)
        self.emulation_cpu_ns += time.thread_time_ns() - started
        return frame

    def _append(self, frame: bytes, sample_ns: int, ready_ns: int, sample: SampleLike | None) -> None:
        self._ready_ns = ready_ns
        self._pipe.append(frame)
        self._pipe_packets += packets(frame)
        self._append_truth(sample_ns, ready_ns, sample)
        self._cond.notify_all()

    def _append_truth(self, sample_ns: int, ready_ns: int, sample: SampleLike | None) -> None:
        stamp = -1 if sample is None else int(sample[0])
        self._truth.append(FrameTruth(self._frames_produced, sample_ns, ready_ns, stamp))
        self._frames_produced += 1

    def _push(self, session: int, frame: bytes) -> int | None:
        """Queue a frame, waiting while the pipe is full; the time it got in if it had to wait
        (else 0), or None if the session ended meanwhile."""
        need = packets(frame)
        blocked_ns = 0
        while self._pipe_packets + need > self.config.pipe_packets and self._pipe:
            if self._session != session:
                return None
            self._cond.wait()
            blocked_ns = time.monotonic_ns()
        if self._session != session:
            return None
        self._pipe.append(frame)
        self._pipe_packets += need
        self._cond.notify_all()
        return blocked_ns
