"""Script ports 30001-30003: they only receive URScript; a complete program is handed on.

A program is complete at its top-level ``end`` line after a ``def name():`` (or ``sec``) line;
ur-rtde writes the whole ``rtde_control`` program to 30003 and never reads the socket.
"""

from __future__ import annotations

import logging
import re
import socket
from collections.abc import Callable

from sim.controller.reactor import Connection, Reactor

_log = logging.getLogger(__name__)

_START = re.compile(rb"^(def|sec) \w+\(\):", re.MULTILINE)
_END = re.compile(rb"^end[ \t\r]*$", re.MULTILINE)
_MAX_PROGRAM_BYTES = 4 * 1024 * 1024


class ScriptConnection(Connection):
    """One script client; calls `on_program(text)` for each complete program received."""

    def __init__(self, sock: socket.socket, reactor: Reactor, on_program: Callable[[str], None]) -> None:
        super().__init__(sock, reactor)
        self.on_program = on_program
        self._buffer = bytearray()

    def on_data(self, data: bytes) -> None:
        self._buffer += data
        while True:
            start = _START.search(self._buffer)
            if start is None:
                if len(self._buffer) > _MAX_PROGRAM_BYTES:
                    self._buffer.clear()
                return
            end = _END.search(self._buffer, start.end())
            if end is None:
                return
            program = bytes(self._buffer[start.start() : end.end()])
            del self._buffer[: end.end()]
            _log.debug("script port: program of %d bytes received", len(program))
            self.on_program(program.decode("utf-8", "replace"))
