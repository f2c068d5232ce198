"""Script ports 30001-30003: they only receive URScript; a complete program is handed on.

A program is complete at its top-level ``end`` line after a ``def name():`` (or ``sec``) line;
ur-rtde writes the whole ``rtde_control`` program to 30003 and never reads the socket.

Bounds (issue 13): lines before a program are dropped as they arrive; a program longer than
`MAX_PROGRAM_BYTES` without its ``end`` closes the connection (ur-rtde's is about 42 kB); each
byte is searched once, so a program arriving in many pieces costs no more than one in one piece.
"""

from __future__ import annotations

import logging
import re
import socket
import time
from collections.abc import Callable

from sim.controller.reactor import Connection, Reactor

_log = logging.getLogger(__name__)

_START = re.compile(rb"^(def|sec) \w+\(\):", re.MULTILINE)
_END = re.compile(rb"^end[ \t\r]*$", re.MULTILINE)
MAX_PROGRAM_BYTES = 2 * 1024 * 1024


class ScriptConnection(Connection):
    """One script client; calls `on_program(text)` for each complete program received."""

    def __init__(self, sock: socket.socket, reactor: Reactor, on_program: Callable[[str], None]) -> None:
        super().__init__(sock, reactor)
        self.on_program = on_program
        self._in_program = False  # the inbox starts with a program's first line
        self._scanned = 0  # inbox bytes already searched (always whole lines)

    def consume(self, until_ns: int) -> bool:
        inbox = self.inbox
        while True:
            # Markers are whole lines: search only the lines complete so far.
            newline = inbox.rfind(b"\n", self._scanned)
            complete = newline + 1 if newline >= 0 else self._scanned
            if not self._in_program:
                start = _START.search(inbox, self._scanned, complete)
                if start is None:
                    del inbox[:complete]  # text outside a program is not kept
                    self._scanned = 0
                    return self._bounded()
                del inbox[: start.start()]
                complete -= start.start()
                self._in_program = True
                self._scanned = start.end() - start.start()
            end = _END.search(inbox, self._scanned, complete)
            if end is None:
                self._scanned = max(self._scanned, complete)
                return self._bounded()
            program = bytes(inbox[: end.end()])
            del inbox[: end.end()]
            self._in_program = False
            self._scanned = 0
            _log.debug("script port: program of %d bytes received", len(program))
            self.on_program(program.decode("utf-8", "replace"))
            if self.closed:
                return False
            if time.monotonic_ns() >= until_ns:
                return bool(inbox)

    def _bounded(self) -> bool:
        if len(self.inbox) > MAX_PROGRAM_BYTES:
            self.warn("program over %d bytes without its end, closing", MAX_PROGRAM_BYTES)
            self.close()
        return False

    def on_close(self) -> None:
        self._in_program = False
        self._scanned = 0
