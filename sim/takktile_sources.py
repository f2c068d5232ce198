"""What the emulated TakkTile board measures: pressure sources.

A source answers `latest()` with the fingertip's six taxel pressures (absolute kPa, channel order
0..5) and its temperature, or None while it has nothing yet. The board calls it once per frame
it produces, from its own thread. A replayed board's source answers instead with the counts its
chips converted when the trial was recorded (`RecordedCounts`, `ReplayFeedSource`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol, runtime_checkable

log = logging.getLogger(__name__)

ATMOSPHERE_KPA = 101.325
ROOM_TEMPERATURE_C = 25.0
TAXELS = 6


class PressureSample(NamedTuple):
    """One reading of the world under the fingertip."""

    stamp_ns: int  # when the world computed it (its monotonic clock)
    pressures_kpa: tuple[float, ...]  # six absolute pressures, channel order 0..5
    temperature_c: float


class RecordedCounts(NamedTuple):
    """One recorded frame: every alive barometer's 10-bit counts, row-major, as its chips gave them."""

    stamp_ns: int  # when the replay serves it: its recorded sample time, re-based (monotonic)
    padc: tuple[int, ...]
    tadc: tuple[int, ...]


#: What `latest()` may return: a PressureSample or any (stamp_ns, pressures_kpa, temperature_c),
#: or, from a replay, the recorded counts.
SampleLike = tuple[int, Sequence[float], float] | RecordedCounts


class PressureSource(Protocol):
    """Anything that can say what the six taxels feel now."""

    def latest(self) -> SampleLike | None: ...


@runtime_checkable
class TimedPressureSource(PressureSource, Protocol):
    """A source that can also say what the taxels felt at a given (monotonic) time: the board
    asks it for each conversion's own start."""

    def at(self, when_ns: int) -> SampleLike | None: ...


class ConstantSource:
    """A fingertip at rest: the same pressures and temperature for ever."""

    def __init__(
        self,
        pressures_kpa: Sequence[float] = (ATMOSPHERE_KPA,) * TAXELS,
        temperature_c: float = ROOM_TEMPERATURE_C,
    ) -> None:
        if len(pressures_kpa) != TAXELS:
            raise ValueError(f"a fingertip has {TAXELS} taxels, got {len(pressures_kpa)} pressures")
        self._pressures = tuple(float(p) for p in pressures_kpa)
        self._temperature_c = float(temperature_c)

    def latest(self) -> PressureSample:
        return PressureSample(time.monotonic_ns(), self._pressures, self._temperature_c)


class ScriptedSource:
    """Pressures from a function of the call number (0, 1, 2, ...): one call per board frame."""

    def __init__(
        self,
        pressures_kpa: Callable[[int], Sequence[float]],
        temperature_c: float = ROOM_TEMPERATURE_C,
    ) -> None:
        self._pressures_kpa = pressures_kpa
        self._temperature_c = float(temperature_c)
        self.calls = 0

    def latest(self) -> PressureSample:
        k, self.calls = self.calls, self.calls + 1
        pressures = tuple(float(p) for p in self._pressures_kpa(k))
        return PressureSample(time.monotonic_ns(), pressures, self._temperature_c)


class WorldSampleLike(Protocol):
    """The fields of `sim.feed.WorldSample` this adapter reads."""

    @property
    def stamp_ns(self) -> int: ...

    @property
    def pressure_kpa(self) -> Sequence[float]: ...

    @property
    def temperature_c(self) -> float: ...


class FeedClientLike(Protocol):
    """What the adapter needs of `sim.feed.FeedClient`: the newest world sample, or None."""

    def latest(self) -> WorldSampleLike | None: ...


class FeedSource:
    """Adapts a connected `sim.feed.FeedClient` to `PressureSource`.

    The client is connected (and closed) by whoever owns it; this only reads `latest()`.
    """

    def __init__(self, client: FeedClientLike) -> None:
        self._client = client

    def latest(self) -> PressureSample | None:
        sample = self._client.latest()
        if sample is None:
            return None
        return PressureSample(
            int(sample.stamp_ns),
            tuple(float(p) for p in sample.pressure_kpa),
            float(sample.temperature_c),
        )


class RecordedFramesLike(Protocol):
    """What `ReplayFeedSource` needs of `sim.feed.FeedClient`: the recorded frames it received."""

    def recorded_frame(self, now_ns: int) -> RecordedCounts | None: ...


class ReplayFeedSource:
    """The recorded frame a replay rig's feed says is current: the newest one whose (re-based)
    sample time has come, or the oldest received while none has yet (the rig sends frames a little
    ahead of their time, so the board never waits on the network for one)."""

    def __init__(self, client: RecordedFramesLike) -> None:
        self._client = client

    def latest(self) -> RecordedCounts | None:
        return self._client.recorded_frame(time.monotonic_ns())

    def at(self, when_ns: int) -> RecordedCounts | None:
        return self._client.recorded_frame(when_ns)
