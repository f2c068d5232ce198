"""The Robotiq FT300 through the UR controller's Robotiq URCap (docs/ft300.md), over TCP.

    with Ft300UrcapDriver(Ft300UrcapConfig(host="192.168.1.10")) as ft:
        sample = ft.read(timeout_ms=100)       # WrenchSample in N and N·m, or None

The sensor is wired to the robot; the URCap on the controller serves its wrench as text tuples on
TCP port 63351 (`recorder.ft300_urcap_text`). `connect()` opens that connection; `read()` stamps
each tuple with the host monotonic clock when the read that completed it returned, skips what is
not a tuple and drops tuples that are not six finite numbers (`stats()` counts them). The
controller closing the connection, a socket error, or `silence_ms` without a valid tuple is
`DeviceLostError`; `reconnect()` tries once. Zeroing is not offered: the command port 63350
exists but its commands are not documented (docs/ft300.md).
"""

from __future__ import annotations

import logging
import select
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Final, NoReturn

from recorder.errors import (
    DeviceLostError,
    DeviceNotFoundError,
    DeviceTimeoutError,
    RecorderConfigError,
)
from recorder.ft300_urcap_text import URCAP_RATE_HZ, URCAP_STREAM_PORT, TupleParser, Wrench
from recorder.wrench import WrenchSample
from schemas.closing import ConnectsOnEnter

__all__ = ["Ft300UrcapConfig", "Ft300UrcapDriver", "Ft300UrcapStats"]

log = logging.getLogger(__name__)

#: Appended to connection errors: what to check on the robot.
PENDANT_HINT: Final = (
    "check that the robot controller is on and reachable from this host, that the Robotiq FT "
    "sensor URCap is installed on it, and that the URCap's dashboard on the teach pendant shows "
    "the sensor's values"
)


@dataclass(frozen=True, kw_only=True)
class Ft300UrcapConfig:
    """Which controller, and how patient the driver is with it."""

    host: str = ""
    port: int = URCAP_STREAM_PORT
    connect_timeout_ms: int = 2000
    silence_ms: int = 500  # no valid tuple for this long while connected: the sensor is lost
    recv_bytes: int = 65536

    def __post_init__(self) -> None:
        if not self.host:
            raise RecorderConfigError("the FT300 URCap needs the UR controller's address, e.g. 192.168.1.10")
        if not 1 <= self.port <= 65535:
            raise RecorderConfigError(f"a TCP port is 1..65535, got {self.port}")
        if self.connect_timeout_ms < 1 or self.recv_bytes < 1:
            raise RecorderConfigError("FT300 URCap connect timeout and recv size must be >= 1")
        period_ms = 1000 / URCAP_RATE_HZ
        if self.silence_ms < 3 * period_ms:
            raise RecorderConfigError(f"silence_ms must be at least 3 periods ({3 * period_ms:g} ms)")

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"


@dataclass(frozen=True, slots=True, kw_only=True)
class Ft300UrcapStats:
    tuples: int
    malformed: int
    non_finite: int
    skipped_bytes: int
    connects: int


class Ft300UrcapDriver(ConnectsOnEnter):
    """One FT300 behind a URCap. The constructor does no I/O; `connect()` does (or `with`)."""

    name: Final = "ft300"

    def __init__(self, config: Ft300UrcapConfig) -> None:
        self.config = config
        self._lock = threading.RLock()
        self._sock: socket.socket | None = None
        self._parser = TupleParser()
        self._pending: deque[WrenchSample] = deque()
        self._seq = 0
        self._last_tuple_ns = 0
        self._connects = 0

    # -- lifecycle -------------------------------------------------------------------------
    def connect(self) -> None:
        cfg = self.config
        with self._lock:
            self._close_socket()
            try:
                sock = socket.create_connection((cfg.host, cfg.port), timeout=cfg.connect_timeout_ms / 1000)
            except ConnectionRefusedError as exc:
                raise DeviceNotFoundError(
                    f"the UR controller at {cfg.address} refused the connection (nothing serves the "
                    f"FT300 there): {PENDANT_HINT}"
                ) from exc
            except TimeoutError as exc:
                raise DeviceTimeoutError(
                    f"no answer from {cfg.address} within {cfg.connect_timeout_ms} ms: {PENDANT_HINT}"
                ) from exc
            except OSError as exc:
                raise DeviceNotFoundError(f"cannot connect to {cfg.address}: {exc}; {PENDANT_HINT}") from exc
            sock.setblocking(False)
            self._sock = sock
            self._last_tuple_ns = time.monotonic_ns()
            self._connects += 1
        log.info("FT300 URCap stream connected on %s", cfg.address)

    def reconnect(self) -> None:
        """Close and connect once; raises `ConnectionError`/`TimeoutError` while it stays gone."""
        self.connect()

    def close(self) -> None:
        """Release the connection; idempotent."""
        with self._lock:
            self._close_socket()

    def stats(self) -> Ft300UrcapStats:
        p = self._parser
        return Ft300UrcapStats(
            tuples=p.tuples,
            malformed=p.malformed,
            non_finite=p.non_finite,
            skipped_bytes=p.skipped_bytes,
            connects=self._connects,
        )

    # -- streaming -------------------------------------------------------------------------
    def read(self, timeout_ms: int) -> WrenchSample | None:
        """The next tuple, or None if none arrived within `timeout_ms`."""
        with self._lock:
            if self._pending:
                return self._pending.popleft()
            sock = self._sock
            if sock is None:
                raise DeviceLostError(f"FT300 URCap on {self.config.address} is not connected")
            silence_ns = self.config.silence_ms * 1_000_000
            deadline = time.monotonic_ns() + timeout_ms * 1_000_000
            while True:
                now = time.monotonic_ns()
                wait_ns = min(deadline, self._last_tuple_ns + silence_ns) - now
                if self._wait_readable(sock, max(0, wait_ns) / 1e9):
                    data = self._recv(sock)
                    self._accept(self._parser.feed(data), time.monotonic_ns())
                    if self._pending:
                        return self._pending.popleft()
                now = time.monotonic_ns()
                silent_ns = now - self._last_tuple_ns
                if silent_ns > silence_ns:
                    self._close_socket()
                    p = self._parser
                    raise DeviceLostError(
                        f"FT300 URCap on {self.config.address} sent no valid tuple for "
                        f"{silent_ns / 1e6:.0f} ms ({p.malformed} malformed, {p.non_finite} non-finite, "
                        f"{p.skipped_bytes} bytes skipped so far): check the sensor on the URCap's "
                        "dashboard on the teach pendant and its cable to the robot"
                    )
                if now >= deadline:
                    return None

    def _wait_readable(self, sock: socket.socket, timeout_s: float) -> bool:
        try:
            ready, _, _ = select.select([sock], [], [], timeout_s)
        except (OSError, ValueError) as exc:
            self._lost(exc)
        return bool(ready)

    def _recv(self, sock: socket.socket) -> bytes:
        try:
            data = sock.recv(self.config.recv_bytes)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            self._lost(exc)
        if not data:
            self._close_socket()
            raise DeviceLostError(
                f"the UR controller at {self.config.address} closed the FT300 stream "
                "(URCap restarted, program stopped or controller rebooting?)"
            )
        return data

    def _lost(self, exc: BaseException) -> NoReturn:
        self._close_socket()
        raise DeviceLostError(f"FT300 URCap on {self.config.address} lost: {exc}") from exc

    def _accept(self, wrenches: list[Wrench], receive_ns: int) -> None:
        for fx, fy, fz, mx, my, mz in wrenches:
            self._pending.append(
                WrenchSample(receive_ns=receive_ns, seq=self._seq, fx=fx, fy=fy, fz=fz, mx=mx, my=my, mz=mz)
            )
            self._seq += 1
            self._last_tuple_ns = receive_ns

    def _close_socket(self) -> None:
        sock, self._sock = self._sock, None
        self._pending.clear()
        self._parser.reset()
        if sock is not None:
            try:
                sock.close()
            except OSError as exc:
                log.debug("closing %s: %s", self.config.address, exc)
