"""Script ports 30001-30003: they only receive URScript; a complete program is handed on.

A program is complete at its top-level ``end`` line after a ``def name():`` (or ``sec``) line;
ur-rtde writes the whole ``rtde_control`` program to 30003 and never reads the socket.

Bounds (issue 13): lines before a program are dropped as they arrive; a program longer than
`MAX_PROGRAM_BYTES` without its ``end`` closes the connection (ur-rtde's is about 42 kB); each
byte is searched once, so a program arriving in many pieces costs no more than one in one piece;
a program that is not UTF-8 text is refused.
"""

from __future__ import annotations

import logging
import re
import socket
import time
from collections.abc import Callable

from sim.controller.reactor import Connection, Reactor

_log = logging.getLogger(__name__)

# A line-start anchor (``^`` with MULTILINE) makes the regex engine try every byte of a long
# line (40 ms for a 2 MB one); a leading newline is a literal it finds at memchr speed. The
# inbox always begins at a line start, so position 0 is tried on its own.
_START_AT = re.compile(rb"(def|sec) \w{1,200}\(\):")
_START_NL = re.compile(rb"\n(def|sec) \w{1,200}\(\):")
_END_NL = re.compile(rb"\nend[ \t\r]*(?=\n)")
MAX_PROGRAM_BYTES = 1024 * 1024


class ScriptConnection(Connection):
    """One script client; calls `on_program(text)` for each complete program received."""

    def __init__(self, sock: socket.socket, reactor: Reactor, on_program: Callable[[str], None]) -> None:
        super().__init__(sock, reactor)
        self.on_program = on_program
        self._in_program = False  # the inbox starts with a program's first line
        self._scanned = 0  # inbox bytes already searched (whole lines, but for the def line)

    def consume(self, until_ns: int) -> bool:
        inbox = self.inbox
        while True:
            # Markers are whole lines: search only the lines complete so far.
            newline = inbox.rfind(b"\n", self._scanned)
            complete = newline + 1 if newline >= 0 else self._scanned
            if not self._in_program:
                start = _find_start(inbox, self._scanned, complete)
                if start is None:
                    del inbox[:complete]  # text outside a program is not kept
                    self._scanned = 0
                    return self._bounded()
                del inbox[:start]
                complete -= start
                self._in_program = True
                self._scanned = 1  # inside the def line: its own newline is not before it
            end = _END_NL.search(inbox, self._scanned - 1, complete)
            if end is None:
                self._scanned = max(self._scanned, complete)
                return self._bounded()
            text = _text_of(inbox, end.end())
            del inbox[: end.end()]
            self._in_program = False
            self._scanned = 0
            if text is None:
                self.warn("a program of %d bytes that is not UTF-8 text refused", end.end())
            else:
                _log.debug("script port: program of %d bytes received", end.end())
                self.on_program(text)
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


def _find_start(inbox: bytearray, scanned: int, complete: int) -> int | None:
    """Where the first program line in ``inbox[scanned:complete]`` begins (`scanned` is 0 or
    just after a newline)."""
    if scanned == 0 and _START_AT.match(inbox, 0, complete):
        return 0
    found = _START_NL.search(inbox, max(scanned - 1, 0), complete)
    return None if found is None else found.start() + 1


def _text_of(inbox: bytearray, size: int) -> str | None:
    """The first `size` bytes as text, decoded in place (no copy); None if not UTF-8. Strict:
    it fails fast at the first bad byte (a replacing decode of 2 MB of binary takes 50 ms)."""
    with memoryview(inbox) as view, view[:size] as program:
        try:
            return str(program, "utf-8")
        except UnicodeDecodeError:
            return None
