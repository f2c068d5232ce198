"""Clocks for the recording loop: host monotonic, and the replay clocks (virtual and paced).

The loop only ever asks a `Clock` for `now_ns()` and to `sleep_until(deadline_ns)`, so a test can
assert its exact schedule and a replay can run it as fast as possible: `VirtualClock.sleep_until`
jumps straight to the deadline after letting its listeners (replay pumps) deliver everything that
"arrived" up to then. `PacedClock` plays recorded time at a multiple of real pace: it sleeps to
each deadline's wall time, then lets its listeners deliver what has arrived by the time it woke,
so a replay's handlers see the samples as they would live.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable


class Clock(Protocol):
    """What the loop and the handlers need of time (integer ns on one monotonic timeline)."""

    def now_ns(self) -> int:
        """The current time."""
        ...

    def sleep_until(self, deadline_ns: int) -> None:
        """Return at (not before) `deadline_ns`; at once if it has passed."""
        ...


@runtime_checkable
class ReplayClock(Clock, Protocol):
    """A clock a replay runs on: listeners (the replay pumps) deliver recorded samples as it moves."""

    @property
    def paced(self) -> bool:
        """True when time follows the wall clock (tick every period, like a live loop)."""
        ...

    def add_listener(self, listener: Callable[[int], object]) -> None:
        """Call `listener(t_ns)` on every `sleep_until`: deliver every sample received by `t_ns`."""
        ...

    def advance_to(self, t_ns: int) -> None:
        """Move time forward to `t_ns` (never backwards) without running listeners."""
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

    paced = False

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


class PacedClock:
    """Recorded time played at `rate` × real pace: `now = t0 + (monotonic − wall0) · rate`.

    `advance_to(t)` re-anchors the timeline so that it reads `t` now (the replay's start).
    `sleep_until(deadline)` sleeps to the deadline's wall time (absolute, so lateness never
    accumulates), then calls the listeners with the time it woke: a sample is delivered once
    its receive time has come, as a live reader would have handed it over. `spin_ns` as in
    `MonotonicClock`. Every wake-up's wall time is kept (`wakes_ns`) for the replay's figures.
    """

    paced = True

    def __init__(self, rate: float, *, start_ns: int = 0, spin_ns: int = 0) -> None:
        if not (rate > 0 and rate < float("inf")):
            raise ValueError(f"rate must be a finite number > 0, got {rate}")
        if spin_ns < 0:
            raise ValueError(f"spin_ns must be >= 0, got {spin_ns}")
        self.rate = rate
        self.spin_ns = spin_ns
        self._t0_ns = start_ns
        self._wall0_ns = time.monotonic_ns()
        self._listeners: list[Callable[[int], object]] = []
        self.wakes_ns: list[int] = []  # wall (monotonic) time of every sleep_until's return

    def now_ns(self) -> int:
        return self._t0_ns + int((time.monotonic_ns() - self._wall0_ns) * self.rate)

    def wall_ns(self, t_ns: int) -> int:
        """The monotonic wall time at which this clock reads `t_ns`."""
        return self._wall0_ns + math.ceil((t_ns - self._t0_ns) / self.rate)

    def add_listener(self, listener: Callable[[int], object]) -> None:
        self._listeners.append(listener)

    def advance_to(self, t_ns: int) -> None:
        """Jump forward to `t_ns` (never backwards): from now on the clock runs on from there.

        Call it before the loop starts (the handler threads read the clock unlocked)."""
        now_wall = time.monotonic_ns()
        if t_ns > self._t0_ns + int((now_wall - self._wall0_ns) * self.rate):
            self._t0_ns, self._wall0_ns = t_ns, now_wall

    def sleep_until(self, deadline_ns: int) -> None:
        wall_deadline = self.wall_ns(deadline_ns)
        remaining = wall_deadline - time.monotonic_ns() - self.spin_ns
        if remaining > 0:
            time.sleep(remaining / 1e9)
        while (now := self.now_ns()) < deadline_ns:
            pass
        self.wakes_ns.append(time.monotonic_ns())
        for listener in self._listeners:
            listener(now)
