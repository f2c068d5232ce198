"""Robotiq FT300 force/torque sensor over its USB/RS-485 adapter (docs/ft300.md), with pyserial.

    with Ft300Driver(Ft300Config(port="/dev/ttyUSB0")) as ft:
        sample = ft.read(timeout_ms=100)       # WrenchSample in N and N·m, or None

`connect()` opens the port, stops a stream left running (the sensor keeps streaming while the
USB side is unplugged or the host process dies: a series of 0xFF bytes stops it), reads the
firmware version and serial number over Modbus RTU, and starts the 100 Hz stream. `read()`
stamps each frame with the host monotonic clock when the read that completed it returned, skips
garbage up to the next header, and drops frames with a bad CRC (`stats()` counts both). A port
error (unplugged adapter) or `silence_ms` without a valid frame while streaming is
`DeviceLostError`; `reconnect()` tries once to get the sensor back. The FTDI adapter's latency
timer is checked at connect (sysfs) and in the frame times (bursts); both warn with the fix.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Final

from recorder.errors import (
    DeviceLostError,
    DeviceProtocolError,
    DeviceTimeoutError,
    RecorderConfigError,
)
from recorder.ft300_frames import (
    BAUD_RATE,
    EXCEPTION_FLAG,
    SLAVE_ADDRESS,
    STOP_BYTE,
    STREAM_OUTPUT,
    STREAM_RATE_HZ,
    FunctionCode,
    RawWrench,
    Register,
    StreamParser,
    crc16_modbus,
    firmware_string,
    read_request,
    serial_string,
    write_request,
)
from recorder.ft300_latency import (
    SYSFS_USB_SERIAL,
    BurstDetector,
    burst_warning,
    read_latency_timer_ms,
    sysfs_warning,
)
from recorder.ft300_serial import SerialPort, open_serial
from recorder.wrench import WrenchSample
from schemas.closing import ConnectsOnEnter

__all__ = ["Ft300Config", "Ft300Driver", "Ft300Info", "Ft300Stats", "WrenchSample"]

log = logging.getLogger(__name__)

PortOpener = Callable[[str, int, float], SerialPort]


@dataclass(frozen=True, kw_only=True)
class Ft300Config:
    """Which port, and how patient the driver is with the sensor."""

    port: str = "/dev/ttyUSB0"
    baud: int = BAUD_RATE
    slave: int = SLAVE_ADDRESS
    poll_ms: int = 10  # pyserial's read timeout: how late read(timeout_ms) may return
    reply_timeout_ms: int = 500  # for each Modbus reply
    detect_stream_ms: int = 60  # listen this long at connect for a stream left running
    stop_bytes: int = 50  # the 0xFF series that stops a stream (the manual: 50, over ~0.5 s)
    stop_s: float = 0.5
    stop_quiet_ms: int = 80  # no byte for this long after the series: the stream has stopped
    stop_timeout_s: float = 2.0
    modbus_settle_s: float = 0.1  # after a stop, before the first Modbus request
    silence_ms: int = 500  # no valid frame for this long while streaming: the sensor is lost
    read_identity: bool = True
    latency_timer_max_ms: int = 2  # warn when the adapter's latency timer is above this
    sysfs_root: Path = field(default=SYSFS_USB_SERIAL)
    burst_window: int = 100  # frames per burst check (1 s at 100 Hz)

    def __post_init__(self) -> None:
        if not self.port:
            raise RecorderConfigError("the FT300 needs a serial port, e.g. /dev/ttyUSB0")
        if self.baud <= 0:
            raise RecorderConfigError(f"FT300 baud must be > 0, got {self.baud}")
        if not 1 <= self.slave <= 247:
            raise RecorderConfigError(f"a Modbus slave address is 1..247, got {self.slave}")
        if self.poll_ms < 1 or self.reply_timeout_ms < 1 or self.detect_stream_ms < 1:
            raise RecorderConfigError("FT300 poll, reply and detect times must be >= 1 ms")
        if self.stop_bytes < 1 or self.stop_s < 0 or self.stop_quiet_ms < 1:
            raise RecorderConfigError("the FT300 stop series needs >= 1 byte, a time >= 0 and quiet >= 1 ms")
        period_ms = 1000 / STREAM_RATE_HZ
        if self.silence_ms < 3 * period_ms:
            raise RecorderConfigError(f"silence_ms must be at least 3 periods ({3 * period_ms:g} ms)")
        if self.burst_window < 10:
            raise RecorderConfigError(f"burst_window must be >= 10 frames, got {self.burst_window}")


@dataclass(frozen=True, kw_only=True)
class Ft300Info:
    """What the sensor and its adapter told us at connect."""

    port: str
    firmware: str = ""
    serial: str = ""
    production_year: int = 0
    latency_timer_ms: int | None = None  # None: not a usb-serial port, or not exposed


@dataclass(frozen=True, slots=True, kw_only=True)
class Ft300Stats:
    frames: int
    crc_errors: int
    skipped_bytes: int
    bursty: bool  # frames arrived in the adapter's latency-timer bursts


class Ft300Driver(ConnectsOnEnter):
    """One FT300. The constructor does no I/O; `connect()` does (or `with`)."""

    name: Final = "ft300"

    def __init__(self, config: Ft300Config | None = None, *, opener: PortOpener | None = None) -> None:
        self.config = config or Ft300Config()
        self._opener = opener or _open
        self._lock = threading.RLock()
        self._port: SerialPort | None = None
        self._parser = StreamParser()
        self._pending: deque[WrenchSample] = deque()
        self._bursts = BurstDetector(window=self.config.burst_window)
        self._seq = 0
        self._last_frame_ns = 0
        self._streaming = False
        self._info: Ft300Info | None = None
        self.latency_warning: str | None = None  # set (and logged once) when the timer is too slow

    # -- lifecycle -------------------------------------------------------------------------
    def connect(self) -> None:
        cfg = self.config
        with self._lock:
            self._close_port()
            self._port = self._opener(cfg.port, cfg.baud, cfg.poll_ms / 1000)
            try:
                latency = self._check_latency_timer()
                self._stop_stream(force=False)
                self._info = Ft300Info(port=cfg.port, latency_timer_ms=latency)
                if cfg.read_identity:
                    self._info = self._identify(self._info)
                self._start_stream()
            except BaseException:
                self._close_port()
                raise
        log.info("FT300 %s (firmware %s) streaming on %s", self._info.serial, self._info.firmware, cfg.port)

    def reconnect(self) -> None:
        """Close and connect once; raises `ConnectionError`/`TimeoutError` while it stays gone."""
        self.connect()

    def close(self) -> None:
        """Stop the stream (best effort) and release the port; idempotent."""
        with self._lock:
            if self._port is not None and self._streaming:
                try:
                    self._send_stop_series()
                except OSError as exc:
                    log.debug("FT300 stop on close failed: %s", exc)
            self._close_port()

    @property
    def info(self) -> Ft300Info:
        if self._info is None:
            raise RuntimeError("Ft300Driver.info is valid after connect()")
        return self._info

    def stats(self) -> Ft300Stats:
        return Ft300Stats(
            frames=self._parser.frames,
            crc_errors=self._parser.crc_errors,
            skipped_bytes=self._parser.skipped_bytes,
            bursty=self.latency_warning is not None,
        )

    # -- streaming -------------------------------------------------------------------------
    def read(self, timeout_ms: int) -> WrenchSample | None:
        """The next frame, or None if none arrived within `timeout_ms`."""
        with self._lock:
            if self._pending:
                return self._pending.popleft()
            if self._port is None or not self._streaming:
                raise DeviceLostError(f"FT300 on {self.config.port} is not connected")
            deadline = time.monotonic_ns() + timeout_ms * 1_000_000
            while True:
                data = self._read_chunk()
                now = time.monotonic_ns()
                if data:
                    self._accept(self._parser.feed(data, now))
                    if self._pending:
                        return self._pending.popleft()
                silent_ns = now - self._last_frame_ns
                if silent_ns > self.config.silence_ms * 1_000_000:
                    self._streaming = False
                    raise DeviceLostError(
                        f"FT300 on {self.config.port} sent no valid frame for {silent_ns / 1e6:.0f} ms "
                        f"({self._parser.crc_errors} CRC errors and {self._parser.skipped_bytes} bytes "
                        "skipped so far): check the sensor's 24 V supply and its cable"
                    )
                if now >= deadline:
                    return None

    def _accept(self, frames: list[RawWrench]) -> None:
        for frame in frames:
            fx, fy, fz = frame.forces_n
            mx, my, mz = frame.moments_nm
            self._pending.append(
                WrenchSample(
                    receive_ns=frame.receive_ns, seq=self._seq, fx=fx, fy=fy, fz=fz, mx=mx, my=my, mz=mz
                )
            )
            self._seq += 1
            self._last_frame_ns = frame.receive_ns
            report = self._bursts.add(frame.receive_ns)
            if report is not None and self.latency_warning is None:
                self.latency_warning = burst_warning(self.config.port, report)
                log.warning("%s", self.latency_warning)

    def _read_chunk(self) -> bytes:
        port = self._require_port()
        try:
            return port.read(max(1, port.in_waiting))
        except OSError as exc:  # SerialException is an OSError
            self._streaming = False
            raise DeviceLostError(f"FT300 on {self.config.port} lost: {exc} (adapter unplugged?)") from exc

    def _require_port(self) -> SerialPort:
        if self._port is None:
            raise DeviceLostError(f"FT300 on {self.config.port} is not connected")
        return self._port

    def _write(self, data: bytes) -> None:
        port = self._require_port()
        try:
            port.write(data)
            port.flush()
        except OSError as exc:
            self._streaming = False
            raise DeviceLostError(f"FT300 on {self.config.port} lost: {exc} (adapter unplugged?)") from exc

    def _close_port(self) -> None:
        port, self._port = self._port, None
        self._streaming = False
        self._pending.clear()
        self._parser.reset()
        self._bursts.reset()
        if port is not None:
            try:
                port.close()
            except OSError as exc:
                log.debug("closing %s: %s", self.config.port, exc)

    # -- connect steps ---------------------------------------------------------------------
    def _check_latency_timer(self) -> int | None:
        cfg = self.config
        latency = read_latency_timer_ms(cfg.port, cfg.sysfs_root)
        if latency is not None and latency > cfg.latency_timer_max_ms:
            self.latency_warning = sysfs_warning(cfg.port, latency)
            log.warning("%s", self.latency_warning)
        return latency

    def _listen(self, ms: float) -> int:
        """Read and discard for `ms`; how many bytes came."""
        deadline = time.monotonic_ns() + int(ms * 1e6)
        received = 0
        while time.monotonic_ns() < deadline:
            received += len(self._read_chunk())
        return received

    def _send_stop_series(self) -> None:
        cfg = self.config
        gap = cfg.stop_s / cfg.stop_bytes
        for _ in range(cfg.stop_bytes):
            self._write(bytes((STOP_BYTE,)))
            if gap > 0:
                time.sleep(gap)
        self._streaming = False

    def _stop_stream(self, *, force: bool) -> None:
        """Stop a stream left running (or, with `force`, one the caller saw); return when the
        line is quiet."""
        cfg = self.config
        port = self._require_port()
        port.reset_input_buffer()
        if not force and self._listen(cfg.detect_stream_ms) == 0:
            return
        log.info("FT300 on %s is already streaming: stopping it", cfg.port)
        deadline = time.monotonic() + cfg.stop_timeout_s
        self._send_stop_series()
        quiet_until = time.monotonic_ns() + cfg.stop_quiet_ms * 1_000_000
        while time.monotonic_ns() < quiet_until:
            if self._read_chunk():
                quiet_until = time.monotonic_ns() + cfg.stop_quiet_ms * 1_000_000
            if time.monotonic() > deadline:
                raise DeviceProtocolError(
                    f"FT300 on {cfg.port} kept streaming after {cfg.stop_bytes} 0xFF bytes "
                    f"for {cfg.stop_timeout_s:g} s; power-cycle the sensor"
                )
        time.sleep(cfg.modbus_settle_s)
        port.reset_input_buffer()

    def _identify(self, info: Ft300Info) -> Ft300Info:
        """Read the identity; if stream frames came instead of a reply (a stream the first listen
        missed), stop it and ask again, once."""
        frames = self._parser.frames
        try:
            return self._read_identity(info)
        except DeviceTimeoutError:
            if self._parser.frames == frames:
                raise
        self._pending.clear()
        log.info("FT300 on %s streamed instead of answering: stopping the stream", self.config.port)
        self._stop_stream(force=True)
        return self._read_identity(info)

    def _read_identity(self, info: Ft300Info) -> Ft300Info:
        firmware = firmware_string(self._read_registers(Register.FIRMWARE_VERSION, 3))
        if not firmware.startswith("F"):
            raise DeviceProtocolError(
                f"Modbus slave {self.config.slave} on {self.config.port} reports firmware {firmware!r}: "
                "not an FT300 (its firmware version starts with 'F')"
            )
        serial = serial_string(self._read_registers(Register.SERIAL_NUMBER, 4))
        (year,) = self._read_registers(Register.PRODUCTION_YEAR, 1)
        return replace(info, firmware=firmware, serial=serial, production_year=year)

    def _read_registers(self, register: int, count: int) -> tuple[int, ...]:
        self._write(read_request(register, count, self.config.slave))
        reply, _ = self._await_reply(FunctionCode.READ_HOLDING_REGISTERS, f"reading register {register}")
        data = reply[3:-2]
        if len(data) != 2 * count:
            raise DeviceProtocolError(
                f"FT300 answered a read of {count} registers at {register} with {len(data)} bytes"
            )
        return tuple(int.from_bytes(data[i : i + 2], "big") for i in range(0, len(data), 2))

    def _start_stream(self) -> None:
        self._write(write_request(Register.SELECT_OUTPUT, (STREAM_OUTPUT,), self.config.slave))
        self._last_frame_ns = time.monotonic_ns()
        self._streaming = True
        try:
            _, rest = self._await_reply(FunctionCode.WRITE_MULTIPLE_REGISTERS, "starting the stream")
        except DeviceTimeoutError:
            if not self._pending:
                self._streaming = False
                raise
            log.info("FT300 on %s streams without having answered the start request", self.config.port)
            return
        self._accept(self._parser.feed(rest, time.monotonic_ns()))

    def _await_reply(self, function: int, doing: str) -> tuple[bytes, bytes]:
        """The slave's reply to `function` and the bytes after it; raises on an exception reply
        or when none comes within `reply_timeout_ms`. Bytes that are no reply are skipped (and
        offered to the stream parser: a stream may start before its reply is seen)."""
        cfg = self.config
        buf = bytearray()
        deadline = time.monotonic_ns() + cfg.reply_timeout_ms * 1_000_000
        while time.monotonic_ns() < deadline:
            buf += self._read_chunk()
            found = _find_reply(bytes(buf), cfg.slave, function)
            if found is None:
                continue
            start, end = found
            reply = bytes(buf[start:end])
            if reply[1] & EXCEPTION_FLAG:
                raise DeviceProtocolError(f"FT300 on {cfg.port} refused {doing}: Modbus exception {reply[2]}")
            return reply, bytes(buf[end:])
        self._accept(self._parser.feed(bytes(buf), time.monotonic_ns()))
        raise DeviceTimeoutError(
            f"no Modbus reply from slave {cfg.slave} on {cfg.port} within {cfg.reply_timeout_ms} ms "
            f"when {doing} ({len(buf)} other bytes received): check the sensor's 24 V supply, its "
            f"RS-485 wiring and that it runs at {cfg.baud} baud"
        )


def _find_reply(buf: bytes, slave: int, function: int) -> tuple[int, int] | None:
    """(start, end) of the first CRC-valid reply of `slave` to `function` in `buf`."""
    for i in range(len(buf) - 4):
        if buf[i] != slave or buf[i + 1] not in (function, function | EXCEPTION_FLAG):
            continue
        if buf[i + 1] & EXCEPTION_FLAG:
            length = 5
        elif function == FunctionCode.READ_HOLDING_REGISTERS:
            length = 5 + buf[i + 2]
        else:
            length = 8
        frame = buf[i : i + length]
        if len(frame) == length and crc16_modbus(frame[:-2]) == int.from_bytes(frame[-2:], "little"):
            return i, i + length
    return None


def _open(port: str, baud: int, timeout_s: float) -> SerialPort:
    return open_serial(port, baud=baud, timeout_s=timeout_s)
