"""An emulated Robotiq FT300 and its FTDI USB/RS-485 adapter, behind a pseudo-terminal.

The driver opens `EmulatedFt300.port` with pyserial as it would /dev/ttyUSB0. The emulator
behaves as the sensor's documents say (docs/ft300.md), quirks included:

* Modbus RTU slave 9: function 3 reads the identity registers (500 firmware, 510 serial, 514
  production year) and the wrench registers 180..185; function 16 writing 0x0200 to register
  410 is answered and starts the stream. Bad CRCs and other slaves' requests get no answer.
* The stream: 16-byte frames (0x20 0x4E, six int16 little-endian, CRC-16/MODBUS) every 10 ms,
  paced at 19200 baud 8N1 (8.3 ms of wire per frame). While streaming the sensor ignores
  Modbus; only a run of 0xFF bytes stops it, after which it takes `modbus_after_stop_s` to
  answer requests again.
* The sensor is powered on its own (24 V): unplugging the USB side does not stop it, and after a
  replug it is still streaming.
* The adapter hands bytes to the host when 62 are waiting or when its latency timer expires:
  16 ms on a fresh FTDI adapter, so by default frames arrive in bursts every 16 ms.

Faults: `unplug()` / `replug()`, `stall(seconds)` (the sensor sends nothing), `inject_garbage()`,
`corrupt_next_crc()`.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import math
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

from recorder.ft300_frames import (
    BAUD_RATE,
    BITS_PER_BYTE,
    FORCE_COUNTS_PER_N,
    MOMENT_COUNTS_PER_NM,
    SLAVE_ADDRESS,
    STOP_BYTE,
    STREAM_OUTPUT,
    FunctionCode,
    Register,
    crc16_modbus,
    encode_frame,
    exception_reply,
    read_reply,
    write_reply,
)

__all__ = ["EmulatedFt300", "Ft300EmulatorConfig", "WrenchFn"]

log = logging.getLogger(__name__)

#: The wrench the sensor measures at `t` seconds since the emulator started: Fx Fy Fz [N], Mx My Mz [N·m].
WrenchFn = Callable[[float], tuple[float, float, float, float, float, float]]

ADAPTER_PACKET_BYTES: Final = 62  # an FTDI full-speed packet's payload (64 bytes less 2 status)
ILLEGAL_DATA_ADDRESS: Final = 2


@dataclass(frozen=True, kw_only=True)
class Ft300EmulatorConfig:
    latency_timer_ms: float = 16.0  # the FTDI default; the fix sets it to 1
    rate_hz: float = 100.0
    baud: int = BAUD_RATE
    slave: int = SLAVE_ADDRESS
    firmware: tuple[int, int, int] = (3, 0, 1)  # shown as FTS-3.0.1 (an assumed version)
    serial_number: int = 42
    production_year: int = 2019
    stop_after_ff_bytes: int = 20  # consecutive 0xFF bytes that stop the stream (assumed; docs/ft300.md)
    modbus_after_stop_s: float = 0.05  # deaf to Modbus this long after a stop (inferred)
    streaming_at_start: bool = False
    link: Path | None = None  # keep a symlink here to the current pty (a stable port across replugs)

    def __post_init__(self) -> None:
        if self.latency_timer_ms <= 0 or self.rate_hz <= 0 or self.baud <= 0:
            raise ValueError("latency_timer_ms, rate_hz and baud must be > 0")


@dataclass
class _Wire:
    """Bytes on the RS-485 line into the adapter, each with the time its stop bit ends."""

    byte_ns: int
    queue: deque[tuple[int, int]] = field(default_factory=deque)
    free_ns: int = 0

    def send(self, data: bytes, now_ns: int) -> None:
        start = max(now_ns, self.free_ns)
        for i, byte in enumerate(data):
            self.queue.append((start + (i + 1) * self.byte_ns, byte))
        self.free_ns = start + len(data) * self.byte_ns

    def arrived(self, now_ns: int) -> int:
        n = 0
        for end, _ in self.queue:
            if end > now_ns:
                break
            n += 1
        return n

    def take(self, n: int) -> bytes:
        return bytes(self.queue.popleft()[1] for _ in range(n))


class EmulatedFt300:
    """The sensor's firmware and its adapter on one thread; `start()` creates the pty."""

    def __init__(self, config: Ft300EmulatorConfig | None = None, wrench: WrenchFn | None = None) -> None:
        self.config = config or Ft300EmulatorConfig()
        self._wrench: WrenchFn = wrench or (lambda t: (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        self._lock = threading.Lock()
        self._period_ns = round(1e9 / self.config.rate_hz)
        self._latency_ns = round(self.config.latency_timer_ms * 1e6)
        self._wire = _Wire(byte_ns=round(BITS_PER_BYTE * 1e9 / self.config.baud))
        self._master: int | None = None
        self._slave: int | None = None
        self._pty_generation = 0  # +1 per open and close: an fd number the loop holds may be reused
        self._slave_path = ""
        self._epoch_ns = 0
        self._tick_origin_ns = 0  # the latency timer restarts whenever the adapter sends
        self._streaming = self.config.streaming_at_start
        self._next_frame_ns = 0
        self._ff_run = 0
        self._rx = bytearray()
        self._deaf_until_ns = 0
        self._stall_until_ns = 0
        self._corrupt_next = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_sent = 0  # frames put on the wire
        self.frames_stalled = 0  # frames not made while stalled
        self.overruns = 0  # bytes the adapter dropped because the host did not read
        self.requests: list[bytes] = []  # valid Modbus requests received, in order
        self.stops = 0  # times a 0xFF run stopped the stream
        self.write_errors: list[int] = []  # errno of failed pty writes
        self.failure: BaseException | None = None  # what stopped the thread, if anything

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> EmulatedFt300:
        self._epoch_ns = self._tick_origin_ns = time.monotonic_ns()
        self._next_frame_ns = self._epoch_ns + self._period_ns
        self._open_pty()
        self._thread = threading.Thread(target=self._run, name="ft300-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        with self._lock:
            self._close_pty()

    def __enter__(self) -> EmulatedFt300:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def port(self) -> str:
        """What the driver opens: the symlink when configured, else the pty's slave."""
        return str(self.config.link) if self.config.link is not None else self._slave_path

    @property
    def streaming(self) -> bool:
        with self._lock:
            return self._streaming

    @property
    def stalled(self) -> bool:
        with self._lock:
            return time.monotonic_ns() < self._stall_until_ns

    # -- faults ----------------------------------------------------------------------------
    def unplug(self) -> None:
        """Pull the USB side: the host's port reads fail; the sensor itself keeps streaming."""
        with self._lock:
            self._close_pty()

    def replug(self) -> None:
        """A new adapter device (a new pty; the symlink, if any, follows it)."""
        with self._lock:
            self._open_pty()

    def stall(self, seconds: float) -> None:
        """The sensor sends nothing and answers nothing for `seconds`."""
        with self._lock:
            self._stall_until_ns = time.monotonic_ns() + round(seconds * 1e9)

    def inject_garbage(self, data: bytes) -> None:
        """Put `data` on the line now (between frames, as noise would)."""
        with self._lock:
            self._wire.send(data, time.monotonic_ns())

    def corrupt_next_crc(self) -> None:
        with self._lock:
            self._corrupt_next = True

    # -- the pty ---------------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing before the driver configures it
        fcntl.fcntl(master, fcntl.F_SETFL, fcntl.fcntl(master, fcntl.F_GETFL) | os.O_NONBLOCK)
        self._master, self._slave = master, slave  # keeping the slave open: no EIO between clients
        self._pty_generation += 1
        self._slave_path = os.ttyname(slave)
        self._wire.queue.clear()
        link = self.config.link
        if link is not None:
            tmp = link.with_name(link.name + ".new")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self._slave_path)
            tmp.replace(link)

    def _close_pty(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None
        self._pty_generation += 1
        if self.config.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.config.link.unlink()

    # -- the loop --------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:
            self.failure = exc
            log.exception("emulated FT300 stopped")
            raise

    def _loop(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                now = time.monotonic_ns()
                self._produce(now)
                self._flush(now)
                master, generation = self._master, self._pty_generation
                wake = self._next_wake(now)
            timeout = max(0.0, (wake - time.monotonic_ns()) / 1e9)
            if master is None:
                self._stop.wait(min(timeout, 0.01))
                continue
            try:
                ready, _, _ = select.select([master], [], [], min(timeout, 0.05))
            except (OSError, ValueError):
                continue  # closed by unplug() meanwhile
            if ready:
                self._receive(master, generation)

    def _next_wake(self, now: int) -> int:
        wake = self._next_frame_ns if self._streaming else now + 50_000_000
        if self._wire.queue:
            wake = min(wake, self._flush_time(self._wire.queue[0][0]))
        return wake

    def _flush_time(self, arrived_ns: int) -> int:
        """When the adapter's latency timer hands a byte that arrived at `arrived_ns` to the host.

        The timer runs from the adapter's last send and expires every `latency_timer_ms` (it
        sends status bytes even with nothing to pass on), so its expiries form a grid that a
        full packet, sent at once, shifts."""
        ticks = math.ceil((arrived_ns - self._tick_origin_ns) / self._latency_ns)
        return self._tick_origin_ns + ticks * self._latency_ns

    def _produce(self, now: int) -> None:
        while self._streaming and self._next_frame_ns <= now:
            due = self._next_frame_ns
            self._next_frame_ns += self._period_ns
            if due < self._stall_until_ns:
                self.frames_stalled += 1
                continue
            frame = encode_frame(self._counts((due - self._epoch_ns) / 1e9))
            if self._corrupt_next:
                self._corrupt_next = False
                frame = frame[:-2] + bytes((frame[-2] ^ 0x5A, frame[-1]))
            self._wire.send(frame, due)
            self.frames_sent += 1

    def _counts(self, t: float) -> tuple[int, int, int, int, int, int]:
        w = self._wrench(t)
        scaled = [round(v * FORCE_COUNTS_PER_N) for v in w[:3]] + [
            round(v * MOMENT_COUNTS_PER_NM) for v in w[3:]
        ]
        c = [max(-32768, min(32767, v)) for v in scaled]
        return (c[0], c[1], c[2], c[3], c[4], c[5])

    def _flush(self, now: int) -> None:
        n = self._wire.arrived(now)
        if n == 0:
            return
        if n < ADAPTER_PACKET_BYTES and now < self._flush_time(self._wire.queue[0][0]):
            return
        if n >= ADAPTER_PACKET_BYTES:
            self._tick_origin_ns = now
        data = self._wire.take(n)
        if self._master is None:
            return  # unplugged: the sensor's bytes go nowhere
        try:
            written = os.write(self._master, data)
        except BlockingIOError:
            written = 0
        except OSError as exc:
            self.write_errors.append(exc.errno or 0)
            log.warning("emulated FT300: writing to the pty failed: %s", exc)
            return
        self.overruns += len(data) - written

    # -- from the host ---------------------------------------------------------------------
    def _receive(self, master: int, generation: int) -> None:
        with self._lock:
            # After an unplug and a replug the number may name the new pty's master (or anything
            # else) and a read on it block for good: read only the pty the select was given,
            # under the lock, so the master is the non-blocking one _open_pty published.
            if generation != self._pty_generation:
                return
            try:
                data = os.read(master, 4096)
            except OSError:
                return
            now = time.monotonic_ns()
            if now < self._stall_until_ns:
                return
            for byte in data:
                self._on_byte(byte, now)
            if not self._streaming:
                self._serve(now)

    def _on_byte(self, byte: int, now: int) -> None:
        if self._streaming:
            self._ff_run = self._ff_run + 1 if byte == STOP_BYTE else 0
            if self._ff_run >= self.config.stop_after_ff_bytes:
                self._streaming = False
                self._ff_run = 0
                self._rx.clear()
                self._deaf_until_ns = now + round(self.config.modbus_after_stop_s * 1e9)
                self.stops += 1
            return
        if now >= self._deaf_until_ns:
            self._rx.append(byte)

    def _serve(self, now: int) -> None:
        """Answer every complete request at the head of the receive buffer."""
        cfg = self.config
        rx = self._rx
        while len(rx) >= 8:
            if rx[0] != cfg.slave or rx[1] not in (
                FunctionCode.READ_HOLDING_REGISTERS,
                FunctionCode.WRITE_MULTIPLE_REGISTERS,
            ):
                del rx[0]
                continue
            length = 8 if rx[1] == FunctionCode.READ_HOLDING_REGISTERS else 9 + rx[6]
            if len(rx) < length:
                return
            request = bytes(rx[:length])
            if crc16_modbus(request[:-2]) != int.from_bytes(request[-2:], "little"):
                del rx[0]
                continue
            del rx[:length]
            self.requests.append(request)
            self._wire.send(self._answer(request, now), now)
            if self._streaming:
                rx.clear()
                return

    def _answer(self, request: bytes, now: int) -> bytes:
        function = request[1]
        register = int.from_bytes(request[2:4], "big")
        count = int.from_bytes(request[4:6], "big")
        if function == FunctionCode.READ_HOLDING_REGISTERS:
            values = [self._register(register + i, now) for i in range(count)]
            if any(v is None for v in values):
                return exception_reply(function, ILLEGAL_DATA_ADDRESS, self.config.slave)
            return read_reply(tuple(v for v in values if v is not None), self.config.slave)
        if register != Register.SELECT_OUTPUT or count != 1:
            return exception_reply(function, ILLEGAL_DATA_ADDRESS, self.config.slave)
        if int.from_bytes(request[7:9], "big") == STREAM_OUTPUT:
            self._streaming = True
            # The first frame follows the reply on the line, a period on.
            self._next_frame_ns = now + self._period_ns
        return write_reply(register, count, self.config.slave)

    def _register(self, address: int, now: int) -> int | None:
        cfg = self.config
        major, minor, patch = cfg.firmware
        table = {
            Register.FIRMWARE_VERSION: ord("F") << 8 | ord("T"),
            Register.FIRMWARE_VERSION + 1: ord("S") << 8 | major,
            Register.FIRMWARE_VERSION + 2: minor << 8 | patch,
            Register.SERIAL_NUMBER: ord("F") << 8 | ord("T"),
            Register.SERIAL_NUMBER + 1: ord("S") << 8,
            Register.SERIAL_NUMBER + 2: cfg.serial_number & 0xFFFF,
            Register.SERIAL_NUMBER + 3: cfg.serial_number >> 16 & 0xFFFF,
            Register.PRODUCTION_YEAR: cfg.production_year,
        }
        if Register.FORCE_X <= address < Register.FORCE_X + 6:
            return self._counts((now - self._epoch_ns) / 1e9)[address - Register.FORCE_X] & 0xFFFF
        return table.get(address)
