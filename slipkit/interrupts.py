"""SIGINT, SIGTERM and SIGHUP for the whole CLI: all three act as Ctrl-C.

`cli.main` installs one handler for the three before it imports anything heavy. By default the
first signal raises `Interrupted` in the main thread (like KeyboardInterrupt) and so does the
second; a command that stops more gently takes the signals over with `Interrupts.taken_over`:
`record` finishes its trial on the first and abandons it on the second, `run` hands them to the
campaign runner (which stops the maneuver and sets the trial aside). The third signal always
ends the process at once (the default action, re-sent): a way out of a cleanup that hangs.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Callable, Iterator
from types import FrameType

#: The signals that stop a command. SIGHUP: the terminal or the SSH session went away.
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def signal_name(signum: int) -> str:
    """SIGINT, SIGTERM, ..."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class Interrupted(BaseException):
    """A stop signal, raised in the main thread.

    A BaseException like KeyboardInterrupt, so `except Exception` never swallows it and every
    `except BaseException` cleanup (the executor halting the arm, a session finishing its file)
    runs; but not a KeyboardInterrupt, so click and typer pass it through to `cli.main`, which
    reports it in one line with the conventional exit status 128 + the signal number.
    """

    def __init__(self, signum: int, message: str = "") -> None:
        self.signum = signum
        self.message = message or f"interrupted ({signal_name(signum)})"
        super().__init__(self.message)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def with_message(self, message: str) -> Interrupted:
        """The same interruption, explained (`raise exc.with_message(...) from exc`)."""
        return Interrupted(self.signum, message)


def _raise(exc: Interrupted) -> None:
    raise exc


class Interrupts:
    """The process-wide signal policy (one instance, `INTERRUPTS`)."""

    def __init__(self) -> None:
        self.count = 0
        self.signum: int | None = None  # the first signal received
        self._first: Callable[[Interrupted], None] = _raise
        self._second: Callable[[], None] | None = None
        self._installed = False

    @property
    def exit_code(self) -> int:
        """128 + the first signal's number (130 for Ctrl-C); 0 before any signal."""
        return 128 + self.signum if self.signum is not None else 0

    def install(self) -> None:
        """Handle SIGINT, SIGTERM and SIGHUP from now on (main thread only)."""
        for sig in SIGNALS:
            signal.signal(sig, self._handle)
        self._installed = True

    @contextlib.contextmanager
    def taken_over(
        self, *, first: Callable[[Interrupted], None], second: Callable[[], None] | None = None
    ) -> Iterator[Interrupts]:
        """While the block runs, the first signal calls `first` (which may raise the exception
        it is given, at once or later) and the second calls `second` (None: raise again).
        Signals received before the block are not replayed."""
        saved = self._first, self._second
        self._first, self._second = first, second
        try:
            yield self
        finally:
            self._first, self._second = saved

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.count == 1:
            self.signum = signum
            self._first(Interrupted(signum))
        elif self.count == 2:
            if self._second is None:
                raise Interrupted(self.signum or signum)
            self._second()
        else:  # the third: whatever is still running, end now
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)


INTERRUPTS = Interrupts()
