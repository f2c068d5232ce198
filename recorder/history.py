"""RobotHistory: recent robot samples, and the robot state they give at a frame's time.

`resolve` answers for one frame (the live loop: one or two frames a tick); `resolve_rows` gives
the same answers for many frames at once with numpy (a replay tick), optionally as the history
stood at given earlier times (what a live loop would have known then). Both are tested equal.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from recorder.handlers import Stamped
from recorder.interp import (
    FloatRows,
    Vector6,
    fraction,
    interpolate_pose,
    interpolate_poses,
    lerp6,
    lerp_rows,
)
from recorder.sources import RobotSample
from recorder.syncconfig import SyncConfig, SyncMode

NAN6: Vector6 = (math.nan,) * 6
I64 = npt.NDArray[np.int64]
Bools = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotAt:
    """The robot state attributed to one frame."""

    valid: bool
    seq: int  # the latest robot sample at or before the frame time (the one used, in `last`)
    age_ns: int  # frame time − that sample's time (>= 0)
    skew_ns: int  # frame time − the time the values represent (0 when interpolated)
    bracketed: bool
    tcp_pose: Vector6
    tcp_speed: Vector6
    tcp_force: Vector6


NO_ROBOT = RobotAt(
    valid=False,
    seq=0,
    age_ns=0,
    skew_ns=0,
    bracketed=False,
    tcp_pose=NAN6,
    tcp_speed=NAN6,
    tcp_force=NAN6,
)


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotRows:
    """`RobotAt` of many frames, as columns."""

    valid: Bools
    seq: I64
    age_ns: I64
    skew_ns: I64
    bracketed: Bools
    tcp_pose: FloatRows  # (n, 6)
    tcp_speed: FloatRows
    tcp_force: FloatRows

    def at(self, i: int) -> RobotAt:
        return RobotAt(
            valid=bool(self.valid[i]),
            seq=int(self.seq[i]),
            age_ns=int(self.age_ns[i]),
            skew_ns=int(self.skew_ns[i]),
            bracketed=bool(self.bracketed[i]),
            tcp_pose=_v6(self.tcp_pose[i]),
            tcp_speed=_v6(self.tcp_speed[i]),
            tcp_force=_v6(self.tcp_force[i]),
        )


@dataclass(frozen=True, slots=True)
class HistoryWindow:
    """Consecutive history samples as arrays (sample-time order)."""

    times: I64  # sample_ns
    receive: I64
    seq: I64
    state: FloatRows  # (m, 18): pose, speed, force

    @property
    def in_receive_order(self) -> bool:
        """Received in sample-time order (then what is known at any time is a prefix)."""
        return bool(np.all(np.diff(self.receive) >= 0))


class RobotHistory:
    """Recent robot samples ordered by sample time; answers "the robot state at time t"."""

    def __init__(self, config: SyncConfig) -> None:
        self.config = config
        self._items: list[Stamped[RobotSample]] = []
        self._times: list[int] = []
        self.latest_receive_ns: int | None = None

    def __len__(self) -> int:
        return len(self._items)

    def add(self, item: Stamped[RobotSample]) -> None:
        t = item.value.sample_ns
        if not self._times or t >= self._times[-1]:
            self._items.append(item)
            self._times.append(t)
        else:  # the clock mapping lowered its offset: keep the order by sample time
            i = bisect.bisect_right(self._times, t)
            self._items.insert(i, item)
            self._times.insert(i, t)
        r = item.receive_ns
        self.latest_receive_ns = r if self.latest_receive_ns is None else max(self.latest_receive_ns, r)

    def trim(self, before_ns: int) -> None:
        """Forget samples taken before `before_ns`, keeping at least the newest two."""
        i = min(bisect.bisect_left(self._times, before_ns), max(0, len(self._times) - 2))
        if i > 0:
            del self._items[:i]
            del self._times[:i]

    def resolve(self, t_ns: int, mode: SyncMode, *, may_wait: bool) -> RobotAt | None:
        """The robot state at `t_ns`; None to wait for data still to come (only if `may_wait`)."""
        if mode == "last":
            return self._last_received(t_ns, may_wait=may_wait)
        return self._interpolated(t_ns, may_wait=may_wait)

    def window(self, from_ns: int, *, received_by_ns: int | None = None) -> HistoryWindow:
        """The samples from the last one taken at or before `from_ns` on (with `received_by_ns`:
        the last one also received by then), as arrays."""
        lo = max(0, bisect.bisect_right(self._times, from_ns) - 1)
        if received_by_ns is not None:
            while lo > 0 and self._items[lo].receive_ns > received_by_ns:
                lo -= 1
        items = self._items[lo:]
        m = len(items)
        state = np.array(
            [(*it.value.tcp_pose, *it.value.tcp_speed, *it.value.tcp_force) for it in items],
            dtype=np.float64,
        ).reshape(m, 18)
        return HistoryWindow(
            times=np.asarray(self._times[lo:], dtype=np.int64),
            receive=np.fromiter((it.receive_ns for it in items), dtype=np.int64, count=m),
            seq=np.fromiter((it.seq for it in items), dtype=np.int64, count=m),
            state=state,
        )

    def resolve_rows(
        self,
        t_ns: I64,
        may_wait: Bools,
        *,
        window: HistoryWindow | None = None,
        known_at_ns: I64 | None = None,
    ) -> RobotRows:
        """`resolve(t, "interpolate", may_wait=w)` of ascending frame times, up to the first wait.

        The rows cover the frames before the first one that must wait (all when none must).
        With `known_at_ns`, frame i sees only the samples received by `known_at_ns[i]` (as a live
        loop would have then); that needs `window.in_receive_order`.
        """
        n = int(t_ns.size)
        w = window if window is not None else self.window(int(t_ns[0]) if n else 0)
        m = int(w.times.size)
        times = w.times if m else np.zeros(1, dtype=np.int64)
        after = np.searchsorted(w.times, t_ns, side="right")  # index of the first sample after t
        if known_at_ns is None:
            known = np.full(n, m)
        else:
            if not w.in_receive_order:
                raise ValueError("known_at_ns needs samples received in sample-time order")
            known = np.searchsorted(w.receive, known_at_ns, side="right")  # a prefix is known
        i = np.minimum(after, known)
        has_a, has_b = i > 0, after < known
        ia, ib = np.maximum(i - 1, 0), np.minimum(after, max(m - 1, 0))
        ta, tb = times[ia], times[ib]
        exact = has_a & (ta == t_ns)
        between = exact | (has_a & has_b & (tb - ta <= self.config.max_bracket_ns))
        wait = ~between & ~has_b & may_wait
        k = int(np.argmax(wait)) if wait.any() else n
        ia, ib, ta, tb, t = ia[:k], ib[:k], ta[:k], tb[:k], t_ns[:k]
        has_a, exact, between = has_a[:k], exact[:k], between[:k]
        nan = np.full((k, 6), math.nan)
        if m:
            pose, speed, force = w.state[:, :6], w.state[:, 6:12], w.state[:, 12:]
            span = (tb - ta).astype(np.float64)
            with np.errstate(divide="ignore", invalid="ignore"):
                u = np.where(span > 0, np.clip((t - ta) / span, 0.0, 1.0), 0.0)
            a_only = (exact | ~between)[:, None]  # on its own sample, or held
            values = [
                np.where(a_only, rows[ia], mix(rows[ia], rows[ib], u))
                for rows, mix in ((pose, interpolate_poses), (speed, lerp_rows), (force, lerp_rows))
            ]
            pose_at, speed_at, force_at = (np.where(has_a[:, None], v, nan) for v in values)
            seq = np.where(has_a, w.seq[ia], 0)
        else:
            pose_at = speed_at = force_at = nan
            seq = np.zeros(k, dtype=np.int64)
        age = np.where(has_a, t - ta, 0)
        return RobotRows(
            valid=between | (has_a & (age <= self.config.max_robot_age_ns)),
            seq=seq,
            age_ns=age,
            skew_ns=np.where(between, 0, age),
            bracketed=between,
            tcp_pose=pose_at,
            tcp_speed=speed_at,
            tcp_force=force_at,
        )

    def items(self) -> list[Stamped[RobotSample]]:
        """The samples, in sample-time order."""
        return list(self._items)

    def _interpolated(self, t_ns: int, *, may_wait: bool) -> RobotAt | None:
        i = bisect.bisect_right(self._times, t_ns)
        a = self._items[i - 1] if i > 0 else None
        b = self._items[i] if i < len(self._items) else None
        if a is not None and (a.value.sample_ns == t_ns or (b is not None and self._bracket(a, b))):
            return self._between(a, b, t_ns)
        if b is None and may_wait:
            return None
        return self._held(a, t_ns)

    def _bracket(self, a: Stamped[RobotSample], b: Stamped[RobotSample]) -> bool:
        return b.value.sample_ns - a.value.sample_ns <= self.config.max_bracket_ns

    def _between(self, a: Stamped[RobotSample], b: Stamped[RobotSample] | None, t_ns: int) -> RobotAt:
        va = a.value
        age = t_ns - va.sample_ns
        if b is None or age == 0:
            pose, speed, force = va.tcp_pose, va.tcp_speed, va.tcp_force
        else:
            vb = b.value
            u = fraction(va.sample_ns, vb.sample_ns, t_ns)
            pose = interpolate_pose(va.tcp_pose, vb.tcp_pose, u)
            speed = lerp6(va.tcp_speed, vb.tcp_speed, u)
            force = lerp6(va.tcp_force, vb.tcp_force, u)
        return RobotAt(
            valid=True,
            seq=a.seq,
            age_ns=age,
            skew_ns=0,
            bracketed=True,
            tcp_pose=pose,
            tcp_speed=speed,
            tcp_force=force,
        )

    def _held(self, a: Stamped[RobotSample] | None, t_ns: int) -> RobotAt:
        if a is None:
            return NO_ROBOT
        v = a.value
        age = t_ns - v.sample_ns
        return RobotAt(
            valid=age <= self.config.max_robot_age_ns,
            seq=a.seq,
            age_ns=age,
            skew_ns=age,
            bracketed=False,
            tcp_pose=v.tcp_pose,
            tcp_speed=v.tcp_speed,
            tcp_force=v.tcp_force,
        )

    def _last_received(self, t_ns: int, *, may_wait: bool) -> RobotAt | None:
        # A sample received after t proves every sample received before t is already here.
        if may_wait and (self.latest_receive_ns is None or self.latest_receive_ns <= t_ns):
            return None
        j = bisect.bisect_right(self._times, t_ns) - 1
        while j >= 0 and self._items[j].receive_ns > t_ns:
            j -= 1
        return self._held(self._items[j] if j >= 0 else None, t_ns)


def _v6(row: npt.NDArray[np.float64]) -> Vector6:
    a, b, c, d, e, f = row.tolist()
    return (a, b, c, d, e, f)
