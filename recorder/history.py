"""RobotHistory: recent robot samples, and the robot state they give at frames' times.

One path for any number of frames: `resolve` answers a live tick's one or two frames and a
replay tick's hundred alike, optionally as the history stood at given earlier times (what a loop
ticking every period would have known then; see `recorder.replaygrid`). The samples are kept as
columns, so a tick reads them as array slices without copying.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from recorder.handlers import Stamped
from recorder.interp import FloatRows, Vector6
from recorder.sources import RobotSample
from recorder.syncconfig import SyncConfig, SyncMode
from schemas.rotations import interpolate_rotvec_rows

NAN6: Vector6 = (math.nan,) * 6
I64 = npt.NDArray[np.int64]
Bools = npt.NDArray[np.bool_]
STATE = 18  # pose, speed, force
_INITIAL_CAPACITY = 256


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotRows:
    """The robot state attributed to each of n frames, as columns."""

    valid: Bools
    seq: I64  # the latest robot sample at or before the frame time (the one used, in `last`)
    age_ns: I64  # frame time − that sample's time (>= 0)
    skew_ns: I64  # frame time − the time the values represent (0 when interpolated)
    bracketed: Bools
    tcp_pose: FloatRows  # (n, 6)
    tcp_speed: FloatRows
    tcp_force: FloatRows

    def __len__(self) -> int:
        return int(self.seq.size)


@dataclass(frozen=True, slots=True)
class HistoryWindow:
    """Consecutive history samples as arrays (sample-time order); valid until the next `add`."""

    times: I64  # sample_ns
    receive: I64
    seq: I64
    state: FloatRows  # (m, 18): pose, speed, force

    @property
    def in_receive_order(self) -> bool:
        """Received in sample-time order (then what is known at any time is a prefix)."""
        return bool(np.all(self.receive[1:] >= self.receive[:-1]))

    def where(self, keep: Bools) -> HistoryWindow:
        """The samples where `keep` is true."""
        return HistoryWindow(self.times[keep], self.receive[keep], self.seq[keep], self.state[keep])


class RobotHistory:
    """Recent robot samples ordered by sample time; answers "the robot state at these times"."""

    def __init__(self, config: SyncConfig) -> None:
        self.config = config
        self._times = np.empty(_INITIAL_CAPACITY, dtype=np.int64)
        self._receive = np.empty(_INITIAL_CAPACITY, dtype=np.int64)
        self._seq = np.empty(_INITIAL_CAPACITY, dtype=np.int64)
        self._state = np.empty((_INITIAL_CAPACITY, STATE), dtype=np.float64)
        self._start = self._end = 0  # the samples are rows [start, end)
        self._last_time: int | None = None  # the newest sample time (a Python int: no numpy per add)
        self.latest_receive_ns: int | None = None

    def __len__(self) -> int:
        return self._end - self._start

    def add(self, items: Sequence[Stamped[RobotSample]]) -> None:
        """Add a tick's samples (usually in sample-time order: then as one block)."""
        n = len(items)
        if n == 0:
            return
        times = [it.value.sample_ns for it in items]
        if (self._last_time is not None and times[0] < self._last_time) or times != sorted(times):
            for item in items:  # the clock mapping lowered its offset: keep the order by sample time
                self._insert(item)
            return
        while self._end + n > self._times.size:
            self._make_room()
        s, e = self._end, self._end + n
        self._times[s:e] = times
        self._receive[s:e] = [it.receive_ns for it in items]
        self._seq[s:e] = [it.seq for it in items]
        self._state[s:e] = [(*it.value.tcp_pose, *it.value.tcp_speed, *it.value.tcp_force) for it in items]
        self._end = e
        self._last_time = times[-1]
        self._note_receipts(max(it.receive_ns for it in items))

    def _insert(self, item: Stamped[RobotSample]) -> None:
        """One sample, at its place in sample-time order."""
        if self._end == self._times.size:
            self._make_room()
        v, s, e = item.value, self._start, self._end
        i = s + int(np.searchsorted(self._times[s:e], v.sample_ns, side="right"))
        for column in (self._times, self._receive, self._seq, self._state):
            column[i + 1 : e + 1] = column[i:e].copy()
        self._times[i], self._receive[i], self._seq[i] = v.sample_ns, item.receive_ns, item.seq
        self._state[i] = (*v.tcp_pose, *v.tcp_speed, *v.tcp_force)
        self._end = e + 1
        self._last_time = v.sample_ns if self._last_time is None else max(self._last_time, v.sample_ns)
        self._note_receipts(item.receive_ns)

    def _note_receipts(self, receive_ns: int) -> None:
        latest = self.latest_receive_ns
        self.latest_receive_ns = receive_ns if latest is None else max(latest, receive_ns)

    def trim(self, before_ns: int) -> None:
        """Forget samples taken before `before_ns`, keeping at least the newest two."""
        n = self._end - self._start
        if n <= 2 or self._times[self._start] >= before_ns:
            return
        i = int(np.searchsorted(self._times[self._start : self._end], before_ns, side="left"))
        self._start += min(i, n - 2)

    def window(self, from_ns: int | None = None, *, received_by_ns: int | None = None) -> HistoryWindow:
        """The samples from the last one taken at or before `from_ns` on (with `received_by_ns`:
        the last one also received by then; without `from_ns`: all of them), as array views."""
        s, e = self._start, self._end
        lo = s
        if from_ns is not None and e > s:
            lo = max(s, s + int(np.searchsorted(self._times[s:e], from_ns, side="right")) - 1)
            if received_by_ns is not None:
                while lo > s and self._receive[lo] > received_by_ns:
                    lo -= 1
        return HistoryWindow(self._times[lo:e], self._receive[lo:e], self._seq[lo:e], self._state[lo:e])

    def resolve(
        self,
        t_ns: I64,
        mode: SyncMode,
        may_wait: Bools,
        *,
        window: HistoryWindow | None = None,
        known_at_ns: I64 | None = None,
    ) -> RobotRows:
        """The robot state at ascending frame times `t_ns`, up to the first frame that waits.

        A frame may wait (only where `may_wait`) for data still to come: in `interpolate`, for the
        later bracket; in `last`, for a sample received after it. The rows cover the frames before
        the first one that waits (all when none does). With `known_at_ns` (interpolate only), frame
        i sees only the samples received by `known_at_ns[i]` (as a live loop would have then); that
        needs `window.in_receive_order`.
        """
        if t_ns.size == 0 or (window is None and self._first_waits(int(t_ns[0]), mode, bool(may_wait[0]))):
            return _NONE
        if mode == "last":
            w = window if window is not None else self.window(int(t_ns[0]), received_by_ns=int(t_ns[0]))
            return self._last_received(t_ns, may_wait, w)
        w = window if window is not None else self.window(int(t_ns[0]))
        return interpolated(t_ns, may_wait, w, self.config, known_at_ns=known_at_ns)

    def _first_waits(self, t_ns: int, mode: SyncMode, may_wait: bool) -> bool:
        """The first frame must wait (known without arrays: most live ticks that wait)."""
        if not may_wait:
            return False
        if mode == "last":
            return self.latest_receive_ns is None or self.latest_receive_ns <= t_ns
        return self._last_time is None or self._last_time < t_ns  # no sample at or after it yet

    def _last_received(self, t_ns: I64, may_wait: Bools, w: HistoryWindow) -> RobotRows:
        # A sample received after t proves every sample received before t is already here.
        latest = self.latest_receive_ns
        wait = may_wait & (t_ns >= latest) if latest is not None else may_wait
        k = int(np.argmax(wait)) if np.count_nonzero(wait) else int(t_ns.size)
        t = t_ns[:k]
        # the newest sample (in sample-time order) taken and received at or before each frame
        m = int(w.times.size)
        if m == 0:
            return _rows(t)
        usable = (w.times[:, None] <= t) & (w.receive[:, None] <= t)
        has: Bools = np.any(usable, axis=0)
        ia = np.where(has, m - 1 - np.argmax(usable[::-1], axis=0), 0)
        return _held(t, ia, has, w, self.config)

    def _make_room(self) -> None:
        """Move the samples to the front, growing the columns when they are more than half full."""
        s, e = self._start, self._end
        n = e - s
        size = self._times.size * (2 if n > self._times.size // 2 else 1)
        columns = []
        for column in (self._times, self._receive, self._seq, self._state):
            grown = np.empty((size, *column.shape[1:]), dtype=column.dtype)
            grown[:n] = column[s:e]
            columns.append(grown)
        self._times, self._receive, self._seq, self._state = columns
        self._start, self._end = 0, n


def _frozen(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
    a.flags.writeable = False
    return a


_NONE = RobotRows(  # no frame resolved
    valid=_frozen(np.zeros(0, dtype=np.bool_)),
    seq=_frozen(np.zeros(0, dtype=np.int64)),
    age_ns=_frozen(np.zeros(0, dtype=np.int64)),
    skew_ns=_frozen(np.zeros(0, dtype=np.int64)),
    bracketed=_frozen(np.zeros(0, dtype=np.bool_)),
    tcp_pose=_frozen(np.zeros((0, 6))),
    tcp_speed=_frozen(np.zeros((0, 6))),
    tcp_force=_frozen(np.zeros((0, 6))),
)


def interpolated(
    t_ns: I64, may_wait: Bools, w: HistoryWindow, config: SyncConfig, *, known_at_ns: I64 | None = None
) -> RobotRows:
    """`RobotHistory.resolve` in `interpolate` mode, over the samples of `w` (which must start at
    the last sample taken at or before the first frame, or earlier)."""
    n, m = int(t_ns.size), int(w.times.size)
    if m == 0:
        k = int(np.argmax(may_wait)) if np.count_nonzero(may_wait) else n
        return _rows(t_ns[:k])
    after = np.searchsorted(w.times, t_ns, side="right")  # index of the first sample after t
    if known_at_ns is None:
        i, has_b = after, after < m
    else:
        if not w.in_receive_order:
            raise ValueError("known_at_ns needs samples received in sample-time order")
        known = np.searchsorted(w.receive, known_at_ns, side="right")  # a prefix is known
        i, has_b = np.minimum(after, known), after < known
    ia, ib = i - 1, np.minimum(after, m - 1)  # ia = -1: no sample at or before the frame
    has_a = ia >= 0
    ta, tb = w.times[ia], w.times[ib]
    # bracketed: on a sample (exact), or between two close enough to interpolate across
    exact = has_a & (ta == t_ns)
    between = exact | (has_a & has_b & (tb - ta <= config.max_bracket_ns))
    wait = may_wait & ~(between | has_b)  # no bracket, and the later sample may still come
    if np.count_nonzero(wait):  # count_nonzero, not any(): a few times cheaper on a few rows
        k = int(np.argmax(wait))
        t_ns, ia, ib, ta, tb = t_ns[:k], ia[:k], ib[:k], ta[:k], tb[:k]
        has_a, exact, between = has_a[:k], exact[:k], between[:k]
    state = w.state[ia]
    mix = between & ~exact  # then ta < t < tb: a fraction strictly inside (0, 1)
    mixed = np.count_nonzero(mix)
    if mixed:
        j = slice(None) if mixed == mix.size else mix
        a, b = state[j], w.state[ib[j]]
        u = (t_ns[j] - ta[j]) / (tb[j] - ta[j])
        values = a + (b - a) * u[:, None]
        values[:, 3:6] = interpolate_rotvec_rows(a[:, 3:6], b[:, 3:6], u)
        state[j] = values
    age = t_ns - ta
    valid = between | (age <= config.max_robot_age_ns)
    return _attributed(state, has_a, age, bracketed=between, valid=valid, seq=w.seq[ia])


def _held(t_ns: I64, ia: I64, has_a: Bools, w: HistoryWindow, config: SyncConfig) -> RobotRows:
    """Each frame's state held from sample `ia` (where `has_a`; no robot state elsewhere)."""
    age = t_ns - w.times[ia]
    no = np.zeros(t_ns.size, dtype=np.bool_)
    return _attributed(
        w.state[ia], has_a, age, bracketed=no, valid=age <= config.max_robot_age_ns, seq=w.seq[ia]
    )


def _attributed(
    state: FloatRows, has_a: Bools, age: I64, *, bracketed: Bools, valid: Bools, seq: I64
) -> RobotRows:
    """The rows, from the states and ages of the samples attributed (none where not `has_a`)."""
    skew = np.where(bracketed, 0, age)
    if np.count_nonzero(has_a) < has_a.size:
        state[~has_a] = math.nan
        valid, seq, age, skew = (
            valid & has_a,
            np.where(has_a, seq, 0),
            np.where(has_a, age, 0),
            np.where(has_a, skew, 0),
        )
    return RobotRows(
        valid=valid,
        seq=seq,
        age_ns=age,
        skew_ns=skew,
        bracketed=bracketed,
        tcp_pose=state[:, :6],
        tcp_speed=state[:, 6:12],
        tcp_force=state[:, 12:],
    )


def _rows(t_ns: I64) -> RobotRows:
    """No robot state for these frames."""
    n = int(t_ns.size)
    nan = np.full((n, STATE), math.nan)
    zeros = np.zeros(n, dtype=np.int64)
    return RobotRows(
        valid=np.zeros(n, dtype=np.bool_),
        seq=zeros,
        age_ns=zeros.copy(),
        skew_ns=zeros.copy(),
        bracketed=np.zeros(n, dtype=np.bool_),
        tcp_pose=nan[:, :6],
        tcp_speed=nan[:, 6:12],
        tcp_force=nan[:, 12:],
    )
