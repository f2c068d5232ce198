"""Fault hooks: a loopback line protocol on (host, 30211) to break the rig on purpose in tests.

Send one command per line; each gets one reply line, ``ok ...`` or ``error <message>``:

=========================  ================================================================
``drop``                   close every RTDE (30004) connection now
``stall SECONDS``          send no RTDE data packages for SECONDS (the simulation runs on);
                           0 <= SECONDS <= `MAX_STALL_S`
``protective-stop``        raise a protective stop (``safety_status_bits`` bit 2): motion
                           brakes, the program pauses, ur-rtde commands return False
``clear``                  clear the protective stop (as ``unlock protective stop``)
``reset``                  arm back home at rest, safety cleared, F/T zero reference dropped
                           (the FT300 keeps its bias, as a real sensor does)
``status``                 one JSON object: runtime state, programs received, cycle, cycle
                           lateness (``lateness_us``: p50/p99/max of the recent cycles;
                           ``lateness_peak_us``: the worst since start or ``reset-stats``;
                           ``serve_step_peak_us``: the most CPU time one client's step took,
                           the part of lateness a client causes), connections and bytes
                           buffered per port, the FT300 emulators' counters (``ft300``), ...
``reset-stats``            the peaks, late cycles and overruns back to zero
``ping``                   ``ok pong``
``ft300 drop``             the URCap (63351) closes every client connection; it keeps listening
``ft300 stall SECONDS``    the FT300 goes silent for SECONDS (no tuples, no frames, no Modbus
                           replies); 0 <= SECONDS <= 60
``ft300 garbage``          a few bytes of noise on both lines (no frame header, no parenthesis)
``ft300 unplug``           the serial adapter is pulled: the pty closes, the symlink goes
``ft300 replug``           a new pty; the symlink points at it
``ft300 crc``              the next serial stream frame has a bad CRC
=========================  ================================================================

`FaultClient` is the Python side (the launcher exposes one as ``SimRig.faults``).
"""

from __future__ import annotations

import json
import socket
from collections.abc import Callable
from typing import Any

from sim.controller.reactor import LineConnection, Reactor
from sim.errors import SimConnectionError

FAULT_PORT = 30211
#: The longest stall the channel accepts (s): ur-rtde gives up on a silent robot after 2.5 s.
MAX_STALL_S = 60.0

Handler = Callable[[list[str]], str]


class FaultConnection(LineConnection):
    """One fault-channel client; `handlers` maps a command word to its handler.

    A handler refuses bad arguments by raising ValueError (or IndexError/OverflowError): the
    client gets ``error <message>``.
    """

    def __init__(self, sock: socket.socket, reactor: Reactor, handlers: dict[str, Handler]) -> None:
        super().__init__(sock, reactor)
        self.handlers = handlers

    def on_line(self, raw: bytes) -> None:
        words = raw.decode("utf-8", "replace").split()
        if words:
            self.send((self._answer(words) + "\n").encode())

    def _answer(self, words: list[str]) -> str:
        handler = self.handlers.get(words[0].lower())
        if handler is None:
            return f"error unknown fault command {words[0][:64]!r}; known: {' '.join(self.handlers)}"
        try:
            return "ok " + handler(words[1:])
        except (ValueError, IndexError, OverflowError) as exc:
            return f"error {exc}"


def _command(line: str) -> Callable[[FaultClient], None]:
    """A FaultClient method that sends `line`."""

    def send(self: FaultClient) -> None:
        self.command(line)

    return send


def _timed(line: str) -> Callable[[FaultClient, float], None]:
    """A FaultClient method that sends `line` and a duration in seconds."""

    def send(self: FaultClient, seconds: float) -> None:
        self.command(f"{line} {seconds}")

    return send


class FaultClient:
    """Blocking client of the fault channel; one short connection per call."""

    def __init__(self, host: str, port: int = FAULT_PORT, *, timeout_s: float = 5.0) -> None:
        self.host = host
        self.port = port
        self.timeout_s = timeout_s

    def command(self, line: str) -> str:
        """Send one command line; returns the text after ``ok`` or raises SimConnectionError."""
        try:
            with socket.create_connection((self.host, self.port), self.timeout_s) as sock:
                sock.sendall(line.encode() + b"\n")
                reply = b""
                while not reply.endswith(b"\n"):
                    chunk = sock.recv(65536)
                    if not chunk:
                        break
                    reply += chunk
        except OSError as exc:
            raise SimConnectionError(
                f"Cannot reach the rig's fault channel at {self.host}:{self.port}: {exc}."
            ) from exc
        text = reply.decode().strip()
        if not text.startswith("ok"):
            raise SimConnectionError(f"The rig refused fault command {line!r}: {text}.")
        return text[2:].strip()

    # One method per command of the channel (FaultChannel's handlers).
    drop_rtde = _command("drop")
    stall = _timed("stall")
    protective_stop = _command("protective-stop")
    clear_protective_stop = _command("clear")
    reset = _command("reset")
    reset_stats = _command("reset-stats")

    ft300_drop = _command("ft300 drop")
    ft300_stall = _timed("ft300 stall")
    ft300_garbage = _command("ft300 garbage")
    ft300_unplug = _command("ft300 unplug")
    ft300_replug = _command("ft300 replug")
    ft300_corrupt_crc = _command("ft300 crc")

    def status(self) -> dict[str, Any]:
        result: dict[str, Any] = json.loads(self.command("status"))
        return result
