"""Clocks for the recording loop: host monotonic, and a virtual clock for tests and replay.

The loop only ever asks a `Clock` for `now_ns()` and to `sleep_until(deadline_ns)`, so a test can
assert its exact schedule and a replay can run it as fast as possible: `VirtualClock.sleep_until`
jumps straight to the deadline after letting its listeners (replay pumps) deliver everything that
"arrived" up to then.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """What the loop and the handlers need of time (integer ns on one monotonic timeline)."""

    def now_ns(self) -> int:
        """The current time."""
        ...

    def sleep_until(self, deadline_ns: int) -> None:
        """Return at (not before) `deadline_ns`; at once if it has passed."""
        ...


class MonotonicClock:
    """`time.monotonic_ns`, sleeping to an absolute deadline, optionally with a final spin.

    `time.sleep` overshoots by the timer slack (~50-100 µs on Linux); sleeping until `spin_ns`
    before the deadline and spinning the rest lands within a few µs at the cost of `spin_ns` of
    CPU per tick. The recorder does not need it (its samples are stamped by the readers, not by
    the tick), so the default is no spin.
    """

    def __init__(self, spin_ns: int = 0) -> None:
        if spin_ns < 0:
            raise ValueError(f"spin_ns must be >= 0, got {spin_ns}")
        self.spin_ns = spin_ns

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until(self, deadline_ns: int) -> None:
        remaining = deadline_ns - time.monotonic_ns() - self.spin_ns
        if remaining > 0:
            time.sleep(remaining / 1e9)
        while time.monotonic_ns() < deadline_ns:
            pass


class VirtualClock:
    """A clock that only moves when told to; `sleep_until` jumps, after running its listeners.

    Listeners are called as `listener(deadline_ns)` before time advances, so a replay pump can push
    every recorded sample whose receive time is at or before the deadline. Thread-safe: a handler
    thread reading `now_ns()` sees a consistent value.
    """

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = start_ns
        self._lock = threading.Lock()
        self._listeners: list[Callable[[int], object]] = []

    def now_ns(self) -> int:
        with self._lock:
            return self._now_ns

    def add_listener(self, listener: Callable[[int], object]) -> None:
        """Call `listener(deadline_ns)` on every `sleep_until`, before time moves."""
        self._listeners.append(listener)

    def advance_to(self, t_ns: int) -> None:
        """Move time forward to `t_ns` (never backwards) without running listeners."""
        with self._lock:
            self._now_ns = max(self._now_ns, t_ns)

    def sleep_until(self, deadline_ns: int) -> None:
        target = max(deadline_ns, self.now_ns())
        for listener in self._listeners:
            listener(target)
        self.advance_to(target)
