"""TakkTile USB driver over pyusb (docs/hardware.md §1): find a board, read its calibration, stream frames.

    with TakkTileDriver(TakkTileConfig(rate_hz=100)) as tt:        # the system's libusb
        frame = tt.read_frame()                                     # RawFrame, counts
        kpa, deg_c = tt.compensate(frame)

`backend` is any pyusb backend: `sim.takktile_board.EmulatedTakkTileBackend` plugs the emulated
board in below this code, which is identical for real and emulated boards.

Timing (docs/takktile-firmware.md): the firmware holds at most one frame and starts the next
conversion only when the host has taken it, so a reader that falls behind loses frames (the
board does not make them) and the one it then gets is old. Each `RawFrame` carries its
`receive_ns` and its `sample_ns`, when its barometers sampled (`recorder.takktile_clock`). Read
continuously (a tight `read_frame` loop in a thread); `drain()` discards a waiting frame. A
board that answers but streams nothing for `silence_ms` (its read loop hung on a sensor) is
lost, as an unplugged one is.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Final

import usb.core
import usb.util

from recorder.errors import (
    TAKKTILE_UDEV_HINT,
    DeviceLostError,
    DeviceNotFoundError,
    DeviceProtocolError,
    DeviceTimeoutError,
    RecorderConfigError,
    RecorderError,
)
from recorder.mpl115a2 import COEFFICIENT_BYTES, decode_coefficients
from recorder.takktile_clock import FrameClock
from recorder.takktile_frames import (
    FloatArray,
    FrameDecoder,
    PressureFrame,
    RawFrame,
    TakkTileCalibrator,
    Tare,
)
from recorder.takktile_usb import (
    COLUMNS,
    EP_DATA_IN,
    INTERFACE,
    PIPE_BYTES,
    REQUEST_TYPE_VENDOR_IN,
    ROWS,
    START_WINDEX,
    TIMER_TICK_NS,
    TIMER_TOP,
    UsbDevice,
    VendorRequest,
    dispose,
    find_boards,
    usb_failure,
)
from schemas.closing import ConnectsOnEnter
from schemas.metadata import Calibration

__all__ = [
    "BoardInfo",
    "PressureFrame",
    "RawFrame",
    "TakkTileConfig",
    "TakkTileDriver",
    "Tare",
    "find_boards",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class TakkTileConfig:
    """Which board, how fast, and how its counts are treated."""

    serial: str | None = None  # pick the board with this serial ...
    index: int = 0  # ... else the index-th board, boards sorted by serial
    rate_hz: float = 100.0  # frame rate the sampling timer is set for
    sensor_read_us: float = 120.0  # I2C time per sensor in a frame (estimate, §3.5)
    read_timeout_ms: int = 100
    control_timeout_ms: int = 1000
    read_size: int = 720  # bytes per bulk read (180 sensors, as the vendor library)
    legacy_fold: bool = False  # zeroed counts from folded Padc, like takktile_ros (§6.2)
    unwrap: bool = False  # unwrap modulo-1024 jumps of Padc (§6.4)
    drain_on_start: bool = True  # the first read after connecting discards a waiting frame
    # From a conversion's start to its frame arriving; None: the timer's CCA * 8 us plus the
    # sensor reads. Frames are stamped at their sample time unless stamp_at_receive.
    sample_delay_us: float | None = None
    stamp_at_receive: bool = False
    silence_ms: int = 250  # no frame for this long (at least 3 periods) while streaming: lost

    def __post_init__(self) -> None:
        if self.index < 0:
            raise RecorderConfigError(f"TakkTile index must be >= 0, got {self.index}")
        if not 0 < self.rate_hz <= 5000:
            raise RecorderConfigError(f"TakkTile rate_hz must be in (0, 5000], got {self.rate_hz}")
        if self.sensor_read_us <= 0:
            raise RecorderConfigError(f"sensor_read_us must be > 0, got {self.sensor_read_us}")
        if self.read_timeout_ms < 0 or self.control_timeout_ms < 0:
            raise RecorderConfigError("TakkTile timeouts must be >= 0 ms (0 waits for ever)")
        if self.sample_delay_us is not None and not 0 <= self.sample_delay_us <= 1e6:
            raise RecorderConfigError(
                f"sample_delay_us must be 0..1e6 us (or unset), got {self.sample_delay_us}"
            )
        if self.silence_ms < 1:
            raise RecorderConfigError(f"silence_ms must be >= 1, got {self.silence_ms}")
        if self.read_size < 4 * ROWS * COLUMNS:
            raise RecorderConfigError(f"read_size must be >= {4 * ROWS * COLUMNS} bytes")
        if self.legacy_fold and self.unwrap:
            raise RecorderConfigError(
                "legacy_fold and unwrap exclude each other: the fold is not modulo 1024"
            )

    def timer_value(self, n_alive: int) -> int:
        """The CCA for `rate_hz`: period = CCA * 8 us + n_alive * sensor_read_us. The firmware's
        counter wraps at 1 << 15, so a larger CCA would never fire: such rates are refused."""
        read_ns = n_alive * self.sensor_read_us * 1000
        cca = round((1e9 / self.rate_hz - read_ns) / TIMER_TICK_NS)
        if not 1 <= cca <= TIMER_TOP:
            lo, hi = rate_range(n_alive, self.sensor_read_us)
            raise RecorderConfigError(
                f"rate_hz {self.rate_hz:g} is out of reach with {n_alive} alive sensors: the "
                f"board's timer makes {lo:.2f} to {hi:.0f} Hz (its counter wraps at {TIMER_TOP} "
                "ticks of 8 us, so slower rates never fire)."
            )
        return cca

    def sample_delay_ns(self, timer_value: int, n_alive: int) -> int:
        """From a conversion's start to its frame arriving: configured, or from the timer."""
        if self.sample_delay_us is not None:
            return round(self.sample_delay_us * 1000)
        return round(timer_value * TIMER_TICK_NS + n_alive * self.sensor_read_us * 1000)


def rate_range(n_alive: int, sensor_read_us: float) -> tuple[float, float]:
    """The slowest and fastest frame rates (Hz) the board's timer makes for `n_alive` sensors."""
    read_ns = n_alive * sensor_read_us * 1000
    return 1e9 / (TIMER_TOP * TIMER_TICK_NS + read_ns), 1e9 / (TIMER_TICK_NS + read_ns)


@dataclass(frozen=True, kw_only=True)
class BoardInfo:
    """What the board told us when we connected."""

    serial: str
    hardware_version: str
    firmware_version: str
    alive_map: tuple[int, ...]  # per row, bitmask of alive columns (bit c = column c)
    timer_value: int  # CCA sent with START
    frame_rate_hz: float  # nominal rate for that CCA
    sample_delay_ns: int = 0  # subtracted from receive times (0: frames stamped at receive)
    # sensor -> the sensor whose coefficients the firmware's buffer returned for it (§4)
    coefficient_overflow: tuple[tuple[tuple[int, int], tuple[int, int]], ...] = ()

    @property
    def alive(self) -> tuple[tuple[int, int], ...]:
        """(row, column) of each alive sensor, row-major: the order of every frame array."""
        return tuple((r, c) for r in range(ROWS) for c in range(COLUMNS) if self.alive_map[r] >> c & 1)

    def row_indices(self, row: int) -> tuple[int, ...]:
        """Frame-array indices of `row`'s alive sensors, column order (a fingertip's channels)."""
        return tuple(i for i, (r, _) in enumerate(self.alive) if r == row)

    def rig_fields(self) -> dict[str, Any]:
        """The `schemas.metadata.RigInfo` fields this board fills."""
        return {
            "takktile_serial": self.serial,
            "takktile_firmware": self.firmware_version,
            "alive_map": self.alive_map,
        }


class TakkTileDriver(ConnectsOnEnter):
    """One TakkTile board. The constructor does no I/O; `connect()` does (or `with`)."""

    name: Final = "takktile"

    def __init__(self, config: TakkTileConfig | None = None, *, backend: Any = None) -> None:
        self.config = config or TakkTileConfig()
        self._backend = backend
        self._lock = threading.RLock()
        self._dev: UsbDevice | None = None
        self._serial = self.config.serial  # once connected: the board reconnect() looks for
        self._info: BoardInfo | None = None
        self._calibrator: TakkTileCalibrator | None = None
        self._decoder: FrameDecoder | None = None
        self._needs_drain = False
        self._clock: FrameClock | None = None
        self._last_frame_ns = 0  # the last frame's receive time, or START's
        self.reconnects = 0

    # --- lifecycle -----------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self._dev is not None

    def connect(self) -> None:
        """Open the board, read its identity, alive map and coefficients, start streaming."""
        self._connect(expect_alive_map=None)

    def _connect(self, *, expect_alive_map: tuple[int, ...] | None) -> None:
        with self._lock:
            if self._dev is not None:
                return
            serial, dev = self._select(find_boards(self._backend))
            try:
                self._claim(dev, serial)
                info = self._identify(dev, serial)
                if expect_alive_map is not None and info.alive_map != expect_alive_map:
                    was = replace(info, alive_map=expect_alive_map)
                    raise DeviceLostError(
                        f"TakkTile board {info.serial} came back with other sensors alive "
                        f"({_sensors_changed(was.alive, info.alive)}): not resuming this "
                        "recording with a different channel layout; check the fingertip, then "
                        "record anew."
                    )
                info, calibrator = self._calibration(dev, info)
                self._start(dev, info)
            except BaseException:
                dispose(dev)
                raise
            self._adopt(dev, info, calibrator)
        log.info(
            "TakkTile %s (firmware %s): %d sensors, %.1f Hz (CCA %d)",
            info.serial,
            info.firmware_version,
            len(info.alive),
            info.frame_rate_hz,
            info.timer_value,
        )

    def close(self) -> None:
        """Stop streaming and release the board; idempotent. The tare and info are kept."""
        with self._lock:
            dev, self._dev = self._dev, None
            if dev is None:
                return
            try:
                self._control(dev, VendorRequest.CONFIGURE_TIMER, 0, 0, length=1)
            except RecorderError as exc:
                log.debug("TakkTile %s: stop failed while closing: %s", self._serial, exc)
            dispose(dev)

    def reconnect(self) -> None:
        """Release the (lost) board and connect again to the same serial, and wait for its first
        frame; raises DeviceNotFoundError while it is still gone, DeviceLostError while it
        answers but streams nothing (a hung read loop) or came back with other sensors."""
        with self._lock:
            before = self._info
            dev, self._dev = self._dev, None
            if dev is not None:
                dispose(dev)
            self._connect(expect_alive_map=None if before is None else before.alive_map)
            info = self.info
            try:
                self.read_frame(self._silence_ms(info))
            except DeviceTimeoutError as exc:
                self.close()
                raise DeviceLostError(
                    f"TakkTile board {info.serial} answers but sends no frames: its read loop is "
                    "hung (a sensor stopped answering on the I2C bus); power-cycle the board."
                ) from exc
            self.reconnects += 1

    # --- connect steps ---------------------------------------------------------------------------

    def _select(self, boards: list[tuple[str, UsbDevice]]) -> tuple[str, UsbDevice]:
        serials = [s for s, _ in boards]
        chosen = None
        if self._serial is not None:
            chosen = next((b for b in boards if b[0] == self._serial), None)
        elif self.config.index < len(boards):
            chosen = boards[self.config.index]
        for b in boards:
            if b is not chosen:
                dispose(b[1])
        if chosen is not None:
            return chosen
        if not boards:
            raise DeviceNotFoundError(f"No TakkTile board (USB 59e3:74c7) found. {TAKKTILE_UDEV_HINT}")
        wanted = f"serial {self._serial!r}" if self._serial else f"board index {self.config.index}"
        raise DeviceNotFoundError(
            f"No TakkTile board with {wanted}: connected boards are {', '.join(serials)} (sorted by serial)."
        )

    def _claim(self, dev: UsbDevice, serial: str) -> None:
        try:
            try:
                if dev.is_kernel_driver_active(INTERFACE):
                    dev.detach_kernel_driver(INTERFACE)
            except NotImplementedError:
                pass  # not on this platform
            dev.set_configuration()
            usb.util.claim_interface(dev, INTERFACE)
        except usb.core.USBError as exc:
            raise usb_failure(exc, f"TakkTile board {serial}", "claiming it") from exc

    def _identify(self, dev: UsbDevice, serial: str) -> BoardInfo:
        hardware = self._text(dev, 0, serial)
        firmware = self._text(dev, 1, serial)
        alive = self._control(dev, VendorRequest.SCAN, 0, 0, length=64, serial=serial)
        if len(alive) == 40:
            raise DeviceProtocolError(
                f"TakkTile board {serial} runs the older 'flat' firmware (40-byte alive map), "
                "which slipkit does not support: flash TakkTile-usb firmware 7439576 or later."
            )
        if len(alive) != ROWS:
            raise DeviceProtocolError(
                f"TakkTile board {serial} answered the alive scan with {len(alive)} bytes, not 8."
            )
        alive_map = tuple(b & 0x3F for b in alive)
        n_alive = sum(bin(m).count("1") for m in alive_map)
        if n_alive == 0:
            raise DeviceProtocolError(
                f"TakkTile board {serial} sees no sensors (its alive scan is empty): check the "
                "fingertip's cable to the board."
            )
        cca = self.config.timer_value(n_alive)
        period_ns = cca * TIMER_TICK_NS + n_alive * self.config.sensor_read_us * 1000
        delay_ns = 0 if self.config.stamp_at_receive else self.config.sample_delay_ns(cca, n_alive)
        return BoardInfo(
            serial=serial,
            hardware_version=hardware,
            firmware_version=firmware,
            alive_map=alive_map,
            timer_value=cca,
            frame_rate_hz=1e9 / period_ns,
            sample_delay_ns=delay_ns,
        )

    def _calibration(self, dev: UsbDevice, info: BoardInfo) -> tuple[BoardInfo, TakkTileCalibrator]:
        raw = [
            # Addressed by (row, column), not the vendor library's 5-column index (§6.3).
            self._control(
                dev, VendorRequest.GET_CALIBRATION, c, r, length=COEFFICIENT_BYTES, serial=info.serial
            )
            for r, c in info.alive
        ]
        short = [rc for rc, b in zip(info.alive, raw, strict=True) if len(b) != COEFFICIENT_BYTES]
        if short:
            raise DeviceProtocolError(
                f"TakkTile board {info.serial} sent short coefficient replies for sensors {short}."
            )
        overflow = coefficient_overflow(info.alive, raw)
        if overflow:
            # Every 2x6 board has this (the firmware's, not the user's fault): the calibration
            # record names the sensors, a warning on every connect would be noise.
            log.info(
                "TakkTile %s: the firmware's coefficient buffer (uint8 offset 40*row + 8*column, "
                "docs/hardware.md §1) returned another sensor's coefficients for %s; their absolute "
                "kPa is off by up to a few kPa, zeroed values much less",
                info.serial,
                ", ".join(f"{a} (got {b}'s)" for a, b in overflow),
            )
        zeros = [rc for rc, b in zip(info.alive, raw, strict=True) if not any(b)]
        if zeros:
            log.warning("TakkTile %s: all-zero coefficients for %s", info.serial, zeros)
        previous = self._calibrator  # a reconnect keeps the tare of the same sensors
        tare = previous.tare if previous and previous.alive == info.alive else None
        calibrator = TakkTileCalibrator(
            info.alive,
            decode_coefficients(b"".join(raw)),
            legacy_fold=self.config.legacy_fold,
            unwrap=self.config.unwrap,
            tare=tare,
        )
        return replace(info, coefficient_overflow=overflow), calibrator

    def _start(self, dev: UsbDevice, info: BoardInfo) -> None:
        reply = self._control(
            dev,
            VendorRequest.CONFIGURE_TIMER,
            info.timer_value,
            START_WINDEX,
            length=1,
            serial=info.serial,
        )
        if reply != b"\x01":
            raise DeviceProtocolError(
                f"TakkTile board {info.serial} did not confirm the start of sampling "
                f"(reply {reply.hex() or 'empty'})."
            )
        started_ns = time.monotonic_ns()
        self._last_frame_ns = started_ns
        self._clock = None
        if not self.config.stamp_at_receive:
            spacing = min(info.sample_delay_ns, info.timer_value * TIMER_TICK_NS)
            self._clock = FrameClock(info.sample_delay_ns, spacing)
            self._clock.restart(started_ns)

    def _adopt(self, dev: UsbDevice, info: BoardInfo, calibrator: TakkTileCalibrator) -> None:
        same_board = self._info is not None and self._info.alive == info.alive
        self._dev, self._serial, self._info, self._calibrator = dev, info.serial, info, calibrator
        if not (same_board and self._decoder is not None):
            self._decoder = FrameDecoder(
                len(info.alive), unwrap=self.config.unwrap, label=f"TakkTile board {info.serial}"
            )
        self._needs_drain = self.config.drain_on_start

    def _control(
        self,
        dev: UsbDevice,
        request: VendorRequest,
        value: int = 0,
        index: int = 0,
        *,
        length: int,
        serial: str | None = None,
    ) -> bytes:
        label = f"TakkTile board {serial or self._serial}"
        timeout = self.config.control_timeout_ms
        try:
            reply = dev.ctrl_transfer(REQUEST_TYPE_VENDOR_IN, request, value, index, length, timeout)
        except usb.core.USBError as exc:
            raise usb_failure(exc, label, f"request {request.name}") from exc
        return bytes(reply)

    def _text(self, dev: UsbDevice, index: int, serial: str) -> str:
        """An INFO string: index 0 hardware version, 1 firmware version."""
        raw = self._control(dev, VendorRequest.INFO, 0, index, length=64, serial=serial)
        return raw.decode("ascii", "replace").rstrip("\x00")

    # --- frames --------------------------------------------------------------------------------

    @property
    def info(self) -> BoardInfo:
        """The connected (or last connected) board's identity."""
        if self._info is None:
            raise RecorderError("The TakkTile driver has not connected yet: call connect() first.")
        return self._info

    @property
    def calibrator(self) -> TakkTileCalibrator:
        if self._calibrator is None:
            raise RecorderError("The TakkTile driver has not connected yet: call connect() first.")
        return self._calibrator

    def read_frame(self, timeout_ms: int | None = None) -> RawFrame:
        """The next frame; DeviceTimeoutError if none comes in time, DeviceLostError if the board
        went away (then `reconnect()`), FrameLengthError if it does not match the alive map."""
        dev, decoder = self._dev, self._decoder
        if dev is None or decoder is None:
            raise RecorderError("The TakkTile driver is not connected: call connect() first.")
        if self._needs_drain:
            self._needs_drain = False
            self.drain()
        timeout = self._frame_timeout_ms(self.info) if timeout_ms is None else timeout_ms
        data = self._bulk_read(dev, timeout)
        receive_ns = time.monotonic_ns()
        return decoder.decode(memoryview(data), receive_ns, self._stamp(receive_ns))

    def read(self, timeout_ms: int) -> RawFrame | None:
        """`recorder.sources.Source` reading: the next frame, or None on timeout;
        DeviceLostError once the board has sent nothing for `silence_ms`."""
        try:
            return self.read_frame(timeout_ms)
        except DeviceTimeoutError as exc:
            info = self._info
            silent_ns = time.monotonic_ns() - self._last_frame_ns
            if info is not None and self._dev is not None and silent_ns > self._silence_ms(info) * 1e6:
                raise DeviceLostError(
                    f"TakkTile board {self._serial} sent no frame for {silent_ns / 1e9:.2f} s while "
                    "streaming: its read loop hung, or its sampling stopped."
                ) from exc
            return None

    def _stamp(self, receive_ns: int) -> int:
        """The host took a frame at `receive_ns`: when its barometers sampled."""
        self._last_frame_ns = receive_ns
        clock = self._clock
        if clock is None:
            return receive_ns
        return clock.taken(receive_ns).sample_ns

    def _frame_timeout_ms(self, info: BoardInfo) -> int:
        """A read's default timeout: the configured one, or two periods at slow rates."""
        return max(self.config.read_timeout_ms, math.ceil(2e3 / info.frame_rate_hz) + 20)

    def _silence_ms(self, info: BoardInfo) -> int:
        return max(self.config.silence_ms, math.ceil(3e3 / info.frame_rate_hz))

    def drain(self) -> int:
        """Discard the frame waiting in the board (a kinder firmware's queue: every waiting one);
        the number discarded."""
        dev, info = self._dev, self._info
        if dev is None or info is None:
            return 0
        self._needs_drain = False
        limit = PIPE_BYTES // max(4 * len(info.alive), 1) + 2
        for dropped in range(limit):
            try:
                dev.read(EP_DATA_IN, self.config.read_size, 1)
            except usb.core.USBTimeoutError:
                return dropped
            except usb.core.USBError as exc:
                raise self._lost(exc) from exc
            self._stamp(time.monotonic_ns())  # its taking started the next conversion
        return limit

    def _bulk_read(self, dev: UsbDevice, timeout_ms: int) -> Any:
        try:
            return dev.read(EP_DATA_IN, self.config.read_size, timeout_ms)
        except usb.core.USBTimeoutError as exc:
            info = self._info
            rate = f" (it streams at {info.frame_rate_hz:.0f} Hz)" if info else ""
            raise DeviceTimeoutError(
                f"No frame from TakkTile board {self._serial} within {timeout_ms} ms{rate}: "
                "its sampling may have stopped or stalled."
            ) from exc
        except usb.core.USBError as exc:
            raise self._lost(exc) from exc

    def _lost(self, exc: usb.core.USBError) -> RecorderError:
        return usb_failure(exc, f"TakkTile board {self._serial}", "reading frames")

    # --- calibration -----------------------------------------------------------------------------

    def compensate(self, frame: RawFrame) -> tuple[FloatArray, FloatArray]:
        """(kPa, degC) per alive barometer (MPL115A2 compensation); NaN for failed reads."""
        return self.calibrator.compensate(frame)

    def calibrate(self, frame: RawFrame) -> PressureFrame:
        """kPa, zeroed kPa, zeroed counts and degC of a frame (the /takktile/pressure fields)."""
        return self.calibrator.calibrate(frame)

    def tare(self, frames: Sequence[RawFrame] | None = None, *, n_frames: int = 100) -> Tare:
        """Zero offsets from the median of `frames`, or of `n_frames` fresh frames read now
        (only when no other thread is reading). Stored; call again to re-take it."""
        if frames is None:
            if n_frames < 1:
                raise RecorderConfigError(f"n_frames must be >= 1, got {n_frames}")
            self.drain()
            frames = [self.read_frame() for _ in range(n_frames)]
        return self.calibrator.take_tare(frames)

    def calibration(self) -> Calibration:
        """The trial's `calibration` record: coefficients and tare per alive barometer, naming
        the barometers that got another sensor's coefficients from the firmware."""
        record = self.calibrator.to_metadata()
        got = dict(self.info.coefficient_overflow)
        if not got:
            return record
        barometers = tuple(replace(b, coefficients_of=got.get((b.row, b.column))) for b in record.barometers)
        return replace(record, barometers=barometers)


def coefficient_offset(row: int, column: int) -> int:
    """Where the firmware keeps a sensor's coefficients: `uint8_t 40*row + 8*column` (§4)."""
    return (40 * row + 8 * column) & 0xFF


def coefficient_overflow(
    alive: Sequence[tuple[int, int]], raw: Sequence[bytes]
) -> tuple[tuple[tuple[int, int], tuple[int, int]], ...]:
    """(sensor, the sensor whose coefficients it got) wherever the firmware's buffer layout makes
    a later-read alive sensor overwrite an earlier one's slot, confirmed by identical replies (a
    firmware without the bug answers each sensor with its own bytes)."""
    last_writer = {coefficient_offset(*rc): rc for rc in alive}  # row-major: the last one wins
    reply = dict(zip(alive, raw, strict=True))
    return tuple(
        (rc, writer)
        for rc in alive
        if (writer := last_writer[coefficient_offset(*rc)]) != rc and reply[rc] == reply[writer]
    )


def _sensors_changed(before: Sequence[tuple[int, int]], after: Sequence[tuple[int, int]]) -> str:
    gone, new = sorted(set(before) - set(after)), sorted(set(after) - set(before))
    parts = ([f"missing {gone}"] if gone else []) + ([f"new {new}"] if new else [])
    return ", ".join(parts)
