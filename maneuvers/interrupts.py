"""Where a stop signal may land in the main thread while a campaign runs.

The CLI turns Ctrl-C, SIGTERM and SIGHUP into an exception raised in the main thread, wherever it
is. Three places must not be cut in the middle: a record being serialised into the trial file (a
torn record damages the file), a call to the arm (`maneuvers.arm_link` sends a request and reads
its reply: a reply left unread would answer the next call), and a trial being finished or set
aside. `InterruptGate.hold()` marks them; the signal's exception waits for the end of the hold.
`GatedArm` holds the gate around every call of the arm it wraps.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

from maneuvers.arm import Arm, ArmState


class InterruptGate:
    """Where a stop signal's exception may be raised in the main thread.

    The CLI's signal handler calls `interrupt(exc)`: `exc` is raised at once, or, inside a
    `hold()`, when the outermost hold ends (`hold(release=False)` keeps it for `release()`).
    Only the thread running the campaign holds (the main thread for `slipkit run`; the console's
    worker thread, whose stops come by `post`), and a handler runs between two of its bytecodes,
    so the plain counter needs no lock.
    """

    def __init__(self) -> None:
        self._depth = 0
        self.pending: BaseException | None = None

    def interrupt(self, exc: BaseException) -> None:
        """Raise `exc` now, or when the held section ends (call from a signal handler)."""
        if self._depth:
            self.pending = self.pending or exc
            return
        raise exc

    def post(self, exc: BaseException) -> None:
        """Raise `exc` in the thread running the campaign at the end of its next hold (every
        arm call is one: within a control cycle); called from another thread (the operator's
        console), which it never raises in. One attribute store, so no lock a signal handler
        could deadlock on."""
        self.pending = self.pending or exc

    @contextlib.contextmanager
    def hold(self, *, release: bool = True) -> Iterator[None]:
        """No interrupt raised inside; at the end, raise one that came (unless `release` is False
        or the block raised: that exception goes on, the interrupt waits for `release()`)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if release:
            self.release()

    def release(self) -> None:
        """Raise the interrupt held back, if any (outside every hold)."""
        if self._depth == 0 and self.pending is not None:
            exc, self.pending = self.pending, None
            raise exc


class GatedArm:
    """An `Arm` whose every call runs whole: a signal during one is raised when it returns (a
    control cycle at most, or the call's own timeout), so the executor halts the arm on a link
    that is still in step."""

    def __init__(self, arm: Arm, gate: InterruptGate) -> None:
        self.arm = arm
        self.gate = gate

    def read(self) -> ArmState:
        with self.gate.hold():
            return self.arm.read()

    def read_new(self, previous_controller_s: float | None, until_ns: int, poll_s: float) -> ArmState:
        with self.gate.hold():
            return self.arm.read_new(previous_controller_s, until_ns, poll_s)

    def speed(self, twist: Sequence[float], accel_mps2: float) -> bool:
        with self.gate.hold():
            return self.arm.speed(twist, accel_mps2)

    def stop(self, decel_mps2: float) -> bool:
        with self.gate.hold():
            return self.arm.stop(decel_mps2)

    def move(self, pose: Sequence[float], speed_mps: float, accel_mps2: float) -> bool:
        with self.gate.hold():
            return self.arm.move(pose, speed_mps, accel_mps2)

    def stop_move(self, decel_mps2: float) -> None:
        with self.gate.hold():
            self.arm.stop_move(decel_mps2)

    def zero_force_sensor(self) -> bool:
        with self.gate.hold():
            return self.arm.zero_force_sensor()

    def halt(self) -> bool:
        with self.gate.hold():
            return self.arm.halt()

    def prepare(self) -> None:
        with self.gate.hold():
            self.arm.prepare()
