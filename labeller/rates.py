"""A trial's frame rate, measured from its /sync/sample stamps, and the check that rates agree.

A window is a number of samples, so it only means the same duration in every trial of a dataset
if they share one frame rate. The rate is the median step of the stamps (robust to gaps and
jitter); the rig's nominal rate is used only when a trial has too few samples to measure it.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from labeller.errors import MixedRateError

log = logging.getLogger(__name__)

#: Rates within this relative difference count as one rate (clock drift, jittery imported stamps).
RATE_TOLERANCE = 0.02
_SHOWN = 4  # trial files named per rate in an error


def measured_rate_hz(stamp_ns: npt.NDArray[np.int64]) -> float | None:
    """1 / the median positive stamp step, or None with fewer than two increasing stamps."""
    steps = np.diff(stamp_ns.astype(np.int64))
    steps = steps[steps > 0]
    if steps.shape[0] == 0:
        return None
    return 1e9 / float(np.median(steps.astype(np.float64)))


def frame_rate_hz(stamp_ns: npt.NDArray[np.int64], nominal_hz: float, name: str) -> float:
    """The trial's rate: measured from its stamps, else the rig's nominal rate."""
    measured = measured_rate_hz(stamp_ns)
    if measured is None:
        return nominal_hz
    if not same_rate(measured, nominal_hz):
        log.warning(
            "%s: its stamps step at %.4g Hz but its rig metadata says %.4g Hz; using the stamps",
            name,
            measured,
            nominal_hz,
        )
    return measured


def same_rate(a_hz: float, b_hz: float) -> bool:
    """Whether two rates agree within RATE_TOLERANCE."""
    return abs(a_hz - b_hz) <= RATE_TOLERANCE * max(a_hz, b_hz)


def rate_text(rate_hz: float) -> str:
    """`100 Hz`, `49.95 Hz`."""
    return f"{rate_hz:.4g} Hz"


def check_rates(trials: Sequence[tuple[str, float]], window: int) -> None:
    """Refuse trials (file, rate) whose frame rates differ beyond RATE_TOLERANCE."""
    if not trials:
        return
    rates = [rate for _, rate in trials]
    if same_rate(min(rates), max(rates)):
        return
    groups: list[tuple[float, list[str]]] = []
    for name, rate in sorted(trials, key=lambda t: (t[1], t[0])):
        if groups and same_rate(groups[-1][0], rate):
            groups[-1][1].append(name)
        else:
            groups.append((rate, [name]))
    listing = "; ".join(
        f"{rate_text(rate)}: {', '.join(names[:_SHOWN])}"
        + (f" and {len(names) - _SHOWN} more" if len(names) > _SHOWN else "")
        for rate, names in groups
    )
    raise MixedRateError(
        f"the trials have different frame rates ({listing}), so a window of {window} samples would "
        f"last {window / max(rates):.3g} s in some and {window / min(rates):.3g} s in others; "
        "resample them onto one rate with --resample-hz RATE, or export each rate separately."
    )
