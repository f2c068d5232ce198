"""What each force source can resolve, so a plan never regulates a few newtons on noise (issue 19).

The figures are the makers' own (docs/ft300.md, "What each force source resolves"):

* the Robotiq FT300: signal noise 0.1 N (Robotiq's specification);
* a CB3 controller's TCP force (estimated from joint currents; no sensor): precision ±10 N, a
  standard deviation of 3.6 N measured beside an FT300 (UR's forum, "Internal Force Sensor
  properties");
* an e-Series controller's built-in sensor: UR10e precision 5.0 N, accuracy 5.5 N (UR's data sheet).

A plan's target force must be at least what its source resolves (`min_target_n`), and its contact
threshold must stand above the source's noise (`min_contact_threshold_n`, three standard deviations),
else approaching would "touch" on noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

from maneuvers.errors import PlanError
from recorder.ft300_frames import BAUD_RATE, BITS_PER_BYTE, FRAME_BYTES, STREAM_RATE_HZ

Generation = Literal["cb3", "e-series"]
FORCE_SENSORS = ("ft300", "tcp")


@dataclass(frozen=True, kw_only=True)
class SourcePrecision:
    """How finely one force source reads the normal force."""

    label: str  # in messages: "the FT300 wrist sensor"
    noise_n: float  # one standard deviation of a reading at rest
    min_target_n: float  # the smallest set-point regulated on it

    @property
    def min_contact_threshold_n(self) -> float:
        return 3.0 * self.noise_n


FT300 = SourcePrecision(label="the FT300 wrist sensor", noise_n=0.1, min_target_n=0.5)
CB3_ESTIMATE = SourcePrecision(
    label="a CB3 controller's TCP force estimate (from joint currents, precision ±10 N)",
    noise_n=3.3,
    min_target_n=10.0,
)
E_SERIES_SENSOR = SourcePrecision(
    label="an e-Series controller's built-in force sensor (UR10e precision 5.0 N)",
    noise_n=1.7,
    min_target_n=5.0,
)


#: A fresh FTDI adapter's latency timer: it holds the bytes it received this long before sending
#: them on (docs/ft300.md). The driver warns above 2 ms but runs, so the bound assumes the default.
FTDI_DEFAULT_LATENCY_S: Final = 0.016

#: The longest time from a force at the fingertip to the FT300's reading of it at the host: the
#: force arises just after a sample (one period at 100 Hz), the frame spends 8.3 ms on the 19200-baud
#: line, then waits out the adapter's latency timer. 34.3 ms. (A sensor behind the URCap is relayed
#: by the controller; its delay is not documented, so the same bound is used.)
FT300_READING_LAG_S: Final = (
    1.0 / STREAM_RATE_HZ + FRAME_BYTES * BITS_PER_BYTE / BAUD_RATE + FTDI_DEFAULT_LATENCY_S
)


def reading_lag_s(source: str) -> float:
    """How late `source` ("ft300" or "tcp") reports a force, beyond the control cycle in which the
    executor reads it: the approach model adds it to its reaction delay (maneuvers.ceilings). The
    controller's own TCP force comes in its state, so within the cycle: no lag of its own."""
    if source == "ft300":
        return FT300_READING_LAG_S
    if source == "tcp":
        return 0.0
    raise PlanError(f"unknown force source {source!r}; available: {', '.join(FORCE_SENSORS)}")


def precision_of(source: str, generation: Generation) -> SourcePrecision:
    """The precision of `source` ("ft300" or "tcp") on an arm of `generation`."""
    if source == "ft300":
        return FT300
    if source == "tcp":
        return CB3_ESTIMATE if generation == "cb3" else E_SERIES_SENSOR
    raise PlanError(f"unknown force source {source!r}; available: {', '.join(FORCE_SENSORS)}")


def check_target(where: str, force_n: float, source: str, generation: Generation) -> None:
    """Refuse a set-point the source cannot resolve, naming the source that would."""
    p = precision_of(source, generation)
    if force_n < p.min_target_n:
        better = (
            ""
            if source == "ft300"
            else (
                f'; regulate on the FT300 wrist sensor instead ([rig.force_sensor] source = "ft300", '
                f"resolves {FT300.min_target_n:g} N and up)"
            )
        )
        raise PlanError(
            f"{where}: {force_n:g} N is below what {p.label} resolves ({p.min_target_n:g} N and up){better}"
        )


def check_contact_threshold(where: str, threshold_n: float, source: str, generation: Generation) -> None:
    """Refuse a contact threshold inside the source's noise."""
    p = precision_of(source, generation)
    if threshold_n < p.min_contact_threshold_n:
        raise PlanError(
            f"{where}: {threshold_n:g} N is within the noise of {p.label} (3σ = "
            f"{p.min_contact_threshold_n:g} N): the approach would stop on noise; raise it or use the FT300"
        )
