"""The wrist force/torque sensor as the rig uses it: a reader thread, the tare, the latest wrench.

`FtStream` runs one `StreamHandler` over an FT300 driver (serial or URCap: anything that is a
`Source[WrenchSample]`), so the sensor is lost, gapped and reconnected like the other devices. One
stream serves one trial: the campaign opens it at the start pose to take the tare, the executor
regulates on its newest reading through `maneuvers.sensor_arm.SensorArm`, and the recording session
drains it (`/ft/wrench`) and hands its samples to `FtForceSource` for `/sync/sample`, then closes it.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Sequence

import numpy as np

from recorder.clock import Clock, MonotonicClock
from recorder.errors import DeviceLostError, DeviceTimeoutError, RecorderError
from recorder.ft_mount import FtMount, FtTare, fingertip_wrench, make_tare
from recorder.handlers import HandlerConfig, IntervalGapDetector, Stamped, StreamHandler
from recorder.history import NAN6
from recorder.interp import Vector6, lerp
from recorder.sources import RobotSample, Source
from recorder.wrench import WrenchSample

log = logging.getLogger(__name__)

FT_RATE_HZ = 100.0
FT_PERIOD_NS = round(1e9 / FT_RATE_HZ)
#: The executor refuses a reading older than this: ten frames at 100 Hz. Tighter trips on a loaded
#: 2-core machine, where this process's reader thread can wait 60 ms for the GIL (measured: two
#: campaigns side by side); 100 ms at the fastest approach the ceilings allow is under 4 mm.
DEFAULT_STALE_MS = 100.0
TARE_SILENCE_NS = 1_000_000_000
STALE_RETRIES = 3


class FtStream:
    """A connected wrist sensor with its reader thread, mounting and tare."""

    def __init__(
        self,
        driver: Source[WrenchSample],
        mount: FtMount,
        *,
        config: HandlerConfig | None = None,
        clock: Clock | None = None,
        stale_ms: float = DEFAULT_STALE_MS,
        url: str = "",
    ) -> None:
        self.driver = driver
        self.url = url
        self.mount = mount
        self.clock: Clock = clock or MonotonicClock()
        self.stale_ns = round(stale_ms * 1e6)
        self.handler: StreamHandler[WrenchSample] = StreamHandler(
            driver, config=config, clock=self.clock, gap_detector=IntervalGapDetector(FT_PERIOD_NS)
        )
        self.tare_value: FtTare | None = None
        self._open = False

    @property
    def name(self) -> str:
        return self.driver.name

    def open(self, first_sample_timeout_s: float = 2.0) -> FtStream:
        """Connect, start the reader and wait for the first reading."""
        self.driver.connect()
        self.handler.start()
        self._open = True
        deadline = time.monotonic() + first_sample_timeout_s
        while self.handler.latest() is None:
            if self.handler.failure is not None:
                self.close()
                raise RecorderError(f"the {self.name} reader failed: {self.handler.failure}")
            if time.monotonic() > deadline:
                self.close()
                raise DeviceTimeoutError(
                    f"no reading from the {self.name} force sensor within {first_sample_timeout_s:g} s "
                    "of connecting; check its cable and power (and the URCap, through a controller)"
                )
            time.sleep(0.002)
        return self

    def close(self) -> None:
        if not self._open:
            return
        self._open = False
        self.handler.stop()
        try:
            self.driver.close()
        except Exception as exc:  # closing a lost device may fail; nothing to do about it
            log.debug("closing %s failed: %s", self.name, exc)

    def __enter__(self) -> FtStream:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def latest_raw(self) -> Stamped[WrenchSample]:
        """The newest reading, or DeviceLostError when it is older than `stale_ms`."""
        item = self.handler.latest()
        now = self.clock.now_ns()
        for _ in range(STALE_RETRIES):  # a reader starved of the GIL: let it run, then look again
            if item is not None and now - item.receive_ns <= self.stale_ns:
                break
            time.sleep(0.002)
            item, now = self.handler.latest(), self.clock.now_ns()
        if item is None or now - item.receive_ns > self.stale_ns:
            age = "none yet" if item is None else f"the newest is {(now - item.receive_ns) / 1e6:.0f} ms old"
            raise DeviceLostError(f"no fresh reading from the {self.name} force sensor ({age})")
        return item

    def wrench(self, tcp_pose: Sequence[float]) -> Vector6:
        """The newest reading as the environment's wrench on the fingertip (base frame)."""
        return fingertip_wrench(self.latest_raw().value.wrench, tcp_pose, self.mount, self.tare_value)

    def take_tare(self, tcp_pose: Sequence[float], duration_s: float = 0.2) -> FtTare:
        """Tare at rest out of contact: the mean of the readings that arrive within `duration_s`
        (at rest, a late reading is harmless: it waits up to `silence_s` for one)."""
        readings: list[Vector6] = []
        last_seq = -1
        stamp = 0
        start = self.clock.now_ns()
        deadline = start + round(duration_s * 1e9)
        while self.clock.now_ns() < deadline or not readings:
            item = self.handler.latest()
            if item is not None and item.seq != last_seq and item.receive_ns >= start:
                readings.append(item.value.wrench)
                last_seq, stamp = item.seq, item.receive_ns
            elif self.clock.now_ns() - max(start, stamp) > TARE_SILENCE_NS:
                raise DeviceLostError(f"no reading from the {self.name} force sensor for its tare")
            time.sleep(0.002)
        self.tare_value = make_tare(readings, tcp_pose, self.mount, stamp)
        return self.tare_value


class FtForceSource:
    """`/sync/sample`'s wrench from the wrist sensor: its readings interpolated at each robot
    sample's time, mapped to the fingertip at that sample's pose (`recorder.force.ForceSource`).

    The sync loop drains the stream through `pull()` each tick (so `/ft/wrench` is written) and
    holds a robot sample back until `known_until_ns()` passes it, so the wrench is interpolated,
    not extrapolated. A reading older than `hold_ns` at a robot sample's time gives NaN.
    """

    def __init__(self, stream: FtStream, *, history: int = 256, hold_ns: int = 3 * FT_PERIOD_NS) -> None:
        self.stream = stream
        self.hold_ns = hold_ns
        self._times: deque[int] = deque(maxlen=history)
        self._values: deque[Vector6] = deque(maxlen=history)

    @property
    def name(self) -> str:
        return "ft300"

    def remember(self, items: Sequence[Stamped[WrenchSample]]) -> None:
        """Readings to interpolate in that are not recorded (from before the trial began, so its
        first robot samples have readings around them)."""
        for item in items:
            self._times.append(item.receive_ns)
            self._values.append(item.value.wrench)

    def pull(self) -> list[Stamped[WrenchSample]]:
        items = self.stream.handler.drain()
        self.remember(items)
        return items

    def known_until_ns(self) -> int | None:
        return self._times[-1] if self._times else None

    def reading_at(self, t_ns: int) -> Vector6 | None:
        """The raw reading interpolated at `t_ns` (held up to `hold_ns` past the newest)."""
        times = self._times
        if not times or t_ns < times[0]:
            return None
        if t_ns >= times[-1]:
            return self._values[-1] if t_ns - times[-1] <= self.hold_ns else None
        i = len(times) - 1  # robot samples ask near the newest reading: search from the end
        while times[i - 1] > t_ns:
            i -= 1
        t0, t1 = times[i - 1], times[i]
        if t1 - t0 > self.hold_ns:  # across a gap: nothing to interpolate
            return None
        a, b, c, d, e, f = lerp(
            np.array([self._values[i - 1]]), np.array([self._values[i]]), np.array([(t_ns - t0) / (t1 - t0)])
        )[0].tolist()
        return (a, b, c, d, e, f)

    def wrench(self, sample: RobotSample) -> Vector6:
        reading = self.reading_at(sample.sample_ns)
        if reading is None:
            return NAN6
        return fingertip_wrench(reading, sample.tcp_pose, self.stream.mount, self.stream.tare_value)
