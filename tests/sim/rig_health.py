"""Is a simulated rig still healthy after hostile input? (issue 13 item 15)

Healthy means: the process is alive, a fresh ur-rtde receive interface connects and gets data
at the controller rate, no client step held the controller up (the fault port's
``serve_step_peak_us``, CPU time, since the last ``reset-stats``), no cycle started grossly late
(``lateness_peak_us``, wall time), and nothing escaped a handler.

Two lateness figures because this 2-core machine is shared: at a load average of 8 an idle rig's
cycles start up to ~190 ms late now and then (the scheduler, not the rig), so the wall-clock
peak only catches a rig blocked for long; the CPU time of one serving step is what a client can
cost the cycle whatever the load, and is held to a fraction of one 8 ms cycle.
"""

from __future__ import annotations

import itertools
import time

import pytest
import rtde_receive

from sim.launcher import SimRig

#: The latest a cycle may start (wall clock; see the module docstring for why so loose).
LATENESS_BOUND_MS = 300.0
#: The most CPU time one serving step may take (the reactor's slice is 0.3 ms plus one item).
STEP_BOUND_MS = 5.0


def distinct_timestamps(
    receive: rtde_receive.RTDEReceiveInterface, count: int, timeout_s: float
) -> list[float]:
    """The first `count` distinct controller timestamps the client sees (fewer at the deadline)."""
    seen: set[float] = set()
    end = time.monotonic() + timeout_s
    while len(seen) < count and time.monotonic() < end:
        seen.add(receive.getTimestamp())
        time.sleep(0.0002)
    return sorted(seen)


def assert_receives_at_rate(rig: SimRig, rate_hz: float = 125.0, seconds: float = 0.4) -> None:
    """A fresh RTDEReceiveInterface connects and gets packages `1 / rate_hz` apart (two
    consecutive ones seen prove the rate). The client keeps only the latest package, so a poller
    the machine starves sees fewer: it waits for them against a deadline instead of counting in a
    window."""
    want = round(0.7 * rate_hz * seconds)
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    try:
        assert receive.isConnected()
        seen = distinct_timestamps(receive, want, timeout_s=10 * seconds)
        assert receive.isConnected()
    finally:
        receive.disconnect()
    steps = [round(b - a, 6) for a, b in itertools.pairwise(seen)]
    assert len(seen) >= want, f"{len(seen)} packages in {10 * seconds:g} s"
    assert min(steps) == pytest.approx(1.0 / rate_hz, abs=1e-6)


def assert_rig_healthy(rig: SimRig, rate_hz: float = 125.0) -> dict[str, object]:
    """The checks of the module docstring; returns the rig's last status."""
    assert rig.alive, "the rig process died"
    assert_receives_at_rate(rig, rate_hz)
    status = rig.faults.status()
    peak_ms = float(status["lateness_peak_us"]) / 1000.0
    step_ms = float(status["serve_step_peak_us"]) / 1000.0
    figures = f"lateness peak {peak_ms:.1f} ms, serving step peak {step_ms:.2f} ms CPU"
    assert step_ms < STEP_BOUND_MS, f"one serving step took too long: {figures}"
    assert peak_ms < LATENESS_BOUND_MS, f"a cycle started too late: {figures}"
    assert status["internal_errors"] == 0
    return status


def rss_kib(rig: SimRig) -> int:
    """The rig process's resident memory."""
    text = open(f"/proc/{rig.pid}/status").read()  # noqa: SIM115 - a tiny read
    return int(text.split("VmRSS:")[1].split()[0])
