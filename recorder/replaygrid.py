"""ReplayLoop: a replay's coarse ticks, with the sync samples of a loop ticking every period.

A replay ticks once per `SyncConfig.replay_tick_ns` of recorded time (`stride` deadlines), but its
sync samples must be the ones a loop ticking every period (live, or a fine replay) produces: a
frame is first seen at the first deadline at or after its receive time, resolves at the first
deadline where a robot sample later than it has been received (or one at exactly its time), or
where it has waited `max_wait_ns`, and never before the frame ahead of it. With robot samples received in
sample-time order, what the loop knew at a deadline is a prefix of the history, so these times
follow from the receive times alone; `recorder.history.interpolated(known_at_ns=...)` computes
each frame's state from that prefix. (Received out of order, rare, the tick walks its deadlines
one by one instead.) In `last` mode a frame's state does not depend on when it is resolved, so
a coarse tick resolves as a live one does.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from recorder.history import I64, HistoryWindow, interpolated
from recorder.sync import SyncLoop

NEVER = np.iinfo(np.int64).max


def ceil_to_grid(t_ns: I64, t0_ns: int, period_ns: int) -> I64:
    """The first deadline `t0 + k·period` (k >= 0) at or after each time."""
    k = np.maximum(0, -((t0_ns - t_ns) // period_ns))
    out: I64 = t0_ns + k * period_ns
    return out


def resolution_times(
    t_ns: I64,
    window: HistoryWindow,
    *,
    seen_ns: I64 | None = None,
    t0_ns: int,
    period_ns: int,
    max_wait_ns: int,
    robot_up: bool,
) -> I64:
    """Per frame, the deadline at which a period-by-period loop resolves it: `t_ns` are the
    frames' sample times (where the state is wanted), `seen_ns` their ascending receive times
    (when the loop first sees them; default the sample times).

    `window` must hold every sample from the last one at or before the first frame on, received
    in sample-time order (`HistoryWindow.in_receive_order`).
    """
    first = ceil_to_grid(t_ns if seen_ns is None else seen_ns, t0_ns, period_ns)
    if not robot_up:  # nothing to wait for
        out: I64 = np.maximum.accumulate(first)
        return out
    times, receive = window.times, window.receive
    m = int(times.size)
    later_seen = np.full(t_ns.size, NEVER)  # a sample after the frame received: bracket or gap
    exact_seen = np.full(t_ns.size, NEVER)  # a sample at exactly the frame's time received
    if m:
        after = np.searchsorted(times, t_ns, side="right")
        has = after < m
        later_seen[has] = ceil_to_grid(receive[after[has]], t0_ns, period_ns)
        same = np.searchsorted(times, t_ns, side="left")
        has = same < m
        has[has] = times[same[has]] == t_ns[has]
        exact_seen[has] = ceil_to_grid(receive[same[has]], t0_ns, period_ns)
    timeout = ceil_to_grid(t_ns + max_wait_ns, t0_ns, period_ns)
    at = np.maximum(first, np.minimum(np.minimum(later_seen, exact_seen), timeout))
    out = np.maximum.accumulate(at)
    return out


class ReplayLoop(SyncLoop):
    """A `SyncLoop` (on a virtual clock) ticking on every `stride`-th deadline only.

    With `last_data_ns` (the last sample's receive time) it also ticks at the first deadline at or
    after it, where a loop ticking every period would have seen the end of the data.
    """

    def __init__(self, *, stride: int, last_data_ns: int | None = None, **loop: Any) -> None:
        if stride < 1:
            raise ValueError(f"stride must be >= 1, got {stride}")
        super().__init__(**loop)
        self.stride = stride
        self._last_data_ns = last_data_ns

    def _next_k(self, k: int) -> int:
        if self._last_data_ns is None:
            return k + self.stride
        end_k = max(0, -((self.deadline_ns(0) - self._last_data_ns) // self.period_ns))
        return min(k + self.stride, end_k) if k < end_k else k + self.stride

    def _resolve(self, now_ns: int, *, final: bool) -> None:
        if self.config.mode != "interpolate" or self.stride == 1:
            super()._resolve(now_ns, final=final)
            return
        t, seen = self._pending_times(), self._pending_receipts()
        robot_up = self.robot.connected
        # every frame's state comes from the samples received by its resolution time: from the
        # last sample already received when the first frame arrived on
        window = self.history.window(int(t[0]), received_by_ns=int(seen[0]))
        if not window.in_receive_order:
            self._resolve_deadline_by_deadline(now_ns, final=final, robot_up=robot_up)
            return
        at = resolution_times(
            t,
            window,
            seen_ns=seen,
            t0_ns=self.deadline_ns(0),
            period_ns=self.period_ns,
            max_wait_ns=self.config.max_wait_ns,
            robot_up=robot_up,
        )
        k = t.size if final else int(np.searchsorted(at, now_ns, side="right"))
        if k:
            known_at = np.minimum(at[:k], now_ns)
            no_wait = np.zeros(k, dtype=np.bool_)
            self._emit(t, interpolated(t[:k], no_wait, window, self.config, known_at_ns=known_at))

    def _resolve_deadline_by_deadline(self, now_ns: int, *, final: bool, robot_up: bool) -> None:
        """Robot samples received out of sample-time order: resolve at every deadline since the
        first pending frame arrived, over the samples received by then."""
        everything = self.history.window()
        first = int(ceil_to_grid(self._pending_receipts()[:1], self.deadline_ns(0), self.period_ns)[0])
        for deadline in [*range(first, now_ns, self.period_ns), now_ns]:
            if not self._pending:
                return
            seen = self._pending_receipts() <= deadline  # frames are pending in receive order
            c = int(seen.size if seen.all() else np.argmin(seen))
            if c == 0:
                continue
            t = self._pending_times()[:c]
            last = final and deadline == now_ns
            may_wait = (deadline - t < self.config.max_wait_ns) & (not last and robot_up)
            known = everything.where(everything.receive <= deadline)
            self._emit(t, interpolated(t, may_wait, known, self.config))

    def _pending_receipts(self) -> I64:
        """The pending frames' receive times: when the loop could first see them."""
        return np.fromiter(
            (item.receive_ns for item, _ in self._pending), dtype=np.int64, count=len(self._pending)
        )
