"""The firmware of an emulated TakkTile board (takktile.md §3): vendor requests, sampling timer, pipe.

Timing follows the XMEGA firmware: after START (0xC7 with wValue = CCA) a frame completes every
CCA * 8 us + (alive sensors) * `sensor_read_ns`. Each frame goes into an IN pipe of
`pipe_packets` 64-byte buffers; when the pipe is full the firmware busy-waits, so production
stops until the host reads, and a slow reader receives old frames while a fast one gets each
frame once. One producer thread per streaming board does this on absolute deadlines.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

from sim.errors import SimConfigError
from sim.takktile_chips import SensorBank, alive_sensors
from sim.takktile_descriptors import MAX_PACKET_BYTES, usb_error
from sim.takktile_sources import ATMOSPHERE_KPA, PressureSource, SampleLike

log = logging.getLogger(__name__)

TIMER_TICK_NS: Final = 8_000  # TCC0 at F_CPU/256 = 125 kHz
SCAN_WAIT_S: Final = 0.005  # 0x5C and 0x6C re-scan the bus and wait 5 ms


class VendorRequest(IntEnum):
    """bRequest of the firmware's vendor requests (bmRequestType 0xC0)."""

    INFO = 0x00
    SCAN = 0x5C
    GET_CALIBRATION = 0x6C
    CONFIGURE_TIMER = 0xC7


@dataclass(frozen=True, kw_only=True)
class BoardConfig:
    """One emulated board. Fault settings at the end default to a healthy board."""

    serial: str = "SIM0001"
    alive_map: tuple[int, ...] = (0x3F, 0x3F, 0, 0, 0, 0, 0, 0)  # rows 0 and 1: two fingertips
    fed_rows: tuple[int, ...] = (0,)  # rows whose columns 0..5 feel the source's taxels 0..5
    ambient_kpa: float = ATMOSPHERE_KPA  # what every other alive sensor feels
    seed: int = 0  # coefficients and noise; mixed with the serial so boards differ
    noise_counts: float = 1.0  # Padc noise, standard deviation in counts
    temperature_noise_counts: float = 0.3
    hardware_version: str = "1.0"
    firmware_version: str = "sim-7439576"
    sensor_read_ns: int = 120_000  # I2C time to read one sensor
    pipe_packets: int = 8  # IN pipe: 8 x 64-byte buffers
    # Faults:
    failed_sensors: tuple[tuple[int, int], ...] = ()  # (row, column) whose reads return zeros
    frame_extra_bytes: int = 0  # zero bytes appended to every frame (a misbehaving firmware)
    coefficient_buffer_bug: bool = False  # reproduce the firmware's 5-column buffer (§4)
    permission_denied: bool = False  # opening fails as without the udev rule
    kernel_driver_active: bool = False

    def __post_init__(self) -> None:
        if not self.serial or len(self.serial) > 126 or not self.serial.isprintable():
            raise SimConfigError(f"serial must be 1..126 printable characters, got {self.serial!r}")
        if len(self.alive_map) != 8 or any(not 0 <= m < 64 for m in self.alive_map):
            raise SimConfigError(f"alive_map must be 8 bitmasks of 6 bits, got {self.alive_map!r}")
        if any(not 0 <= r < 8 for r in self.fed_rows):
            raise SimConfigError(f"fed_rows must be rows 0..7, got {self.fed_rows!r}")
        if not 15.0 <= self.ambient_kpa <= 200.0:
            raise SimConfigError(f"ambient_kpa must be 15..200 kPa, got {self.ambient_kpa}")
        if self.noise_counts < 0 or self.temperature_noise_counts < 0:
            raise SimConfigError("noise_counts and temperature_noise_counts must be >= 0")
        if self.sensor_read_ns <= 0 or self.pipe_packets < 1 or self.frame_extra_bytes < 0:
            raise SimConfigError("sensor_read_ns and pipe_packets must be > 0, frame_extra_bytes >= 0")
        dead = [rc for rc in self.failed_sensors if rc not in alive_sensors(self.alive_map)]
        if dead:
            raise SimConfigError(f"failed_sensors {dead} are not alive in alive_map")


def packets(frame: bytes) -> int:
    """64-byte pipe buffers a frame takes; a frame of whole packets also ends with a ZLP."""
    return len(frame) // MAX_PACKET_BYTES + 1


class EmulatedBoard:
    """One board's firmware state. The backend calls the host-side methods with the generation
    of the handle it holds: a handle from before an unplug stays dead after the replug."""

    def __init__(self, config: BoardConfig, source: PressureSource, address: Callable[[], int]) -> None:
        self.config = config
        self._source = source
        self._next_address = address
        self.address = address()
        self.bank = SensorBank(
            alive=alive_sensors(config.alive_map),
            serial=config.serial,
            seed=config.seed,
            fed_rows=config.fed_rows,
            ambient_kpa=config.ambient_kpa,
            noise_counts=config.noise_counts,
            temperature_noise_counts=config.temperature_noise_counts,
            failed=config.failed_sensors,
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
        self._frames_produced = 0
        self._last_sample: SampleLike | None = None
        self._source_failing = False

    # --- state seen by tests and the backend ---------------------------------------------------

    @property
    def serial(self) -> str:
        return self.config.serial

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
    def period_ns(self) -> int:
        """The frame period the last START set (0 before any)."""
        return self._period_ns

    @property
    def frames_produced(self) -> int:
        return self._frames_produced

    @property
    def queued_frames(self) -> int:
        with self._cond:
            return len(self._pipe)

    def frame_period_ns(self, cca: int) -> int:
        return cca * TIMER_TICK_NS + len(self.bank.alive) * self.config.sensor_read_ns

    # --- faults ------------------------------------------------------------------------------

    def unplug(self) -> None:
        """Pull the cable: every I/O raises ENODEV and the board leaves the bus."""
        with self._cond:
            self._plugged = False
            self._halt()
        log.info("emulated TakkTile %s unplugged", self.serial)

    def replug(self) -> None:
        """Plug it back: a new address and generation, not streaming, as after power-up."""
        with self._cond:
            if self._plugged:
                return
            self._plugged = True
            self._generation += 1
            self.address = self._next_address()
            self.configuration = 1
            self.kernel_driver_active = self.config.kernel_driver_active
        log.info("emulated TakkTile %s replugged at address %d", self.serial, self.address)

    def stall(self, seconds: float) -> None:
        """Stop producing frames for `seconds` (a hung I2C bus); reads time out meanwhile."""
        with self._cond:
            self._stall_until_ns = time.monotonic_ns() + int(seconds * 1e9)
            self._cond.notify_all()

    def close(self) -> None:
        """Stop the producer thread (the backend calls this when it is finalised)."""
        with self._cond:
            self._halt()

    def _halt(self) -> None:
        self._session += 1
        self._streaming = False
        self._pipe.clear()
        self._pipe_packets = 0
        self._cond.notify_all()

    # --- host side -----------------------------------------------------------------------------

    def check(self, generation: int) -> None:
        """Raise ENODEV unless the board is plugged and `generation` is current."""
        if not self._plugged or generation != self._generation:
            raise usb_error("no_device")

    def vendor_in(self, generation: int, request: int, value: int, index: int) -> bytes:
        """The reply to a device-to-host vendor request; unknown requests STALL (EPIPE)."""
        self.check(generation)
        if request == VendorRequest.INFO and index in (0, 1):
            text = self.config.hardware_version if index == 0 else self.config.firmware_version
            return text.encode("ascii")
        if request == VendorRequest.SCAN:
            time.sleep(SCAN_WAIT_S)
            return bytes(self.config.alive_map)
        if request == VendorRequest.GET_CALIBRATION:
            time.sleep(SCAN_WAIT_S)
            bug = self.config.coefficient_buffer_bug
            return self.bank.coefficients_at(index, value, buffer_bug=bug)
        if request == VendorRequest.CONFIGURE_TIMER:
            return b"\x01" if self._configure_timer(generation, value, index) else b"\x00"
        raise usb_error("pipe")

    def _configure_timer(self, generation: int, cca: int, index: int) -> bool:
        with self._cond:
            self.check(generation)
            self._halt()  # both start and stop reset the IN pipe
            if index == 0:
                return False
            self._streaming = True
            self._period_ns = self.frame_period_ns(cca)
            session = self._session
        threading.Thread(
            target=self._produce,
            args=(session, self._period_ns),
            name=f"takktile-sim-{self.serial}",
            daemon=True,
        ).start()
        return True

    def read(self, generation: int, size: int, timeout_ms: int) -> bytes:
        """One bulk IN transfer of up to `size` bytes: the oldest frame in the pipe."""
        deadline = None if timeout_ms == 0 else time.monotonic() + timeout_ms / 1000
        with self._cond:
            while True:
                self.check(generation)
                if self._pipe:
                    return self._pop(size)
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    raise usb_error("timeout")
                self._cond.wait(remaining)

    def _pop(self, size: int) -> bytes:
        frame = self._pipe.popleft()
        self._pipe_packets -= packets(frame)
        self._cond.notify_all()
        if len(frame) <= size:
            return frame
        if size % MAX_PACKET_BYTES:
            raise usb_error("overflow")  # the device sent more than the buffer had room for
        rest = frame[size:]  # libusb stops at a full buffer; the rest waits for the next read
        self._pipe.appendleft(rest)
        self._pipe_packets += packets(rest)
        return frame[:size]

    # --- the sampling timer --------------------------------------------------------------------

    def _produce(self, session: int, period_ns: int) -> None:
        due_ns = time.monotonic_ns() + period_ns  # START: one conversion, then the timer
        while True:
            with self._cond:
                start_ns = self._wait_due(session, due_ns)
                if start_ns is None:
                    return
            frame = self._sample() + bytes(self.config.frame_extra_bytes)
            with self._cond:
                blocked = self._push(session, frame)
                if blocked is None:
                    return
            # The timer restarts when the ISR ends: on time, or when the full pipe let go.
            due_ns = max(start_ns, blocked) + period_ns

    def _wait_due(self, session: int, due_ns: int) -> int | None:
        while self._session == session:
            start_ns = max(due_ns, self._stall_until_ns)
            now = time.monotonic_ns()
            if now >= start_ns:
                return start_ns
            self._cond.wait((start_ns - now) / 1e9)
        return None

    def _sample(self) -> bytes:
        """The sensors' reading now; a failing source (the world went away, a bad sample) leaves
        the board reading what it last could, as a real board keeps streaming regardless."""
        try:
            sample = self._source.latest()
            frame = self.bank.frame(sample if sample is not None else self._last_sample)
        except Exception as exc:
            if not self._source_failing:
                log.warning("emulated TakkTile %s: pressure source failed: %s", self.serial, exc)
            self._source_failing = True
            return self.bank.frame(self._last_sample)
        self._source_failing = False
        if sample is not None:
            self._last_sample = sample
        return frame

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
        self._frames_produced += 1
        self._cond.notify_all()
        return blocked_ns
