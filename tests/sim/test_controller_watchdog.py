"""The controller's RTDE watchdog, and what the arm does when ur-rtde's client vanishes.

Modelled on the device: inputs keep their last values and ur-rtde's script keeps its last speedL
when the client goes (the RTDE guide; the script's speed thread), so without a watchdog the arm
keeps moving; ``setWatchdog(f)`` (command 35, ``rtde_set_watchdog("input_int_register_0", f,
"stop")``) stops the program 1/f s after the last write to that register, and is removed when
the program stops. The client is a real ur-rtde in a subprocess killed with SIGKILL, so nothing
of it says goodbye. Ground truth comes from the rig's world feed.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from collections.abc import Callable

import numpy as np
import pytest
import rtde_control

from sim.feed import FeedClient
from sim.launcher import SimRig
from tests.wait import wait_until

MS = 1_000_000
#: A ur-rtde client that arms the watchdog (argv[2] Hz, 0 = none), starts a slow speedL and
#: keeps it fed until it is killed.
CLIENT = textwrap.dedent(
    """
    import sys, time
    import rtde_control
    control = rtde_control.RTDEControlInterface(sys.argv[1])
    if float(sys.argv[2]) > 0:
        assert control.setWatchdog(float(sys.argv[2]))
    print("ready", flush=True)
    while True:
        control.speedL([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0, 0.0)
        time.sleep(0.008)
    """
)


def moving(feed: FeedClient) -> bool:
    sample = feed.latest()
    return sample is not None and float(np.linalg.norm(sample.tcp_twist[:3])) > 0.015


def rest_after(feed: FeedClient, since_ns: int, within_s: float) -> float | None:
    """ms from `since_ns` until the TCP is at rest, or None if it is still moving after `within_s`
    (of the rig's samples: waits until the rig has sent them, however late a loaded machine)."""
    end_ns = since_ns + int(within_s * 1e9)
    wait_until(
        lambda: (s := feed.latest()) is not None and s.stamp_ns >= end_ns, what=f"{within_s} s of feed"
    )
    for sample in feed.history(since_ns):
        if sample.stamp_ns > end_ns:
            break
        if float(np.linalg.norm(sample.tcp_twist[:3])) < 1e-4:
            return (sample.stamp_ns - since_ns) / MS
    return None


def kill_client_mid_motion(rig: SimRig, feed: FeedClient, watchdog_hz: float) -> int:
    """Start the client, wait until the arm moves, SIGKILL it; the kill's monotonic time."""
    proc = subprocess.Popen([sys.executable, "-c", CLIENT, rig.robot_host, str(watchdog_hz)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)  # fmt: skip
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        wait_until(lambda: moving(feed), what="the client's speedL to move the arm")
    finally:
        killed_ns = time.monotonic_ns()
        proc.kill()
        proc.wait(timeout=10)
    return killed_ns


@pytest.mark.slow
def test_without_a_watchdog_a_vanished_client_leaves_the_arm_moving(
    make_sim_rig: Callable[..., SimRig],
) -> None:
    rig = make_sim_rig(lifetime_s=60)
    with FeedClient(*rig.feed_address) as feed:
        killed_ns = kill_client_mid_motion(rig, feed, 0.0)
        assert rest_after(feed, killed_ns, 0.6) is None  # the device keeps the last speedL
    assert rig.faults.status()["runtime_state"] == 2


@pytest.mark.slow
@pytest.mark.parametrize("watchdog_hz", [4.0, 20.0])
def test_the_watchdog_stops_the_program_when_the_client_vanishes(
    make_sim_rig: Callable[..., SimRig], watchdog_hz: float
) -> None:
    rig = make_sim_rig(lifetime_s=60)
    with FeedClient(*rig.feed_address) as feed:
        killed_ns = kill_client_mid_motion(rig, feed, watchdog_hz)
        rest_ms = rest_after(feed, killed_ns, 1.0 / watchdog_hz + 0.4)
    assert rest_ms is not None, "the arm was still moving"
    # 1/f after the last write, then the program stop's braking (20 mm/s at 10 m/s²: 2 ms).
    assert 1e3 / watchdog_hz - 20 <= rest_ms <= 1e3 / watchdog_hz + 60, rest_ms
    status = rig.faults.status()
    assert status["runtime_state"] == 1 and status["watchdog_trips"] == 1
    assert status["watchdog_hz"] is None  # removed with the program


def test_kicks_keep_the_watchdog_fed_and_a_program_stop_removes_it(sim_rig: SimRig) -> None:
    control = rtde_control.RTDEControlInterface(sim_rig.robot_host)
    try:
        # 4 Hz: a kick every 10 ms leaves 0.25 s to spare, more than a loaded machine starves
        # this loop (the watchdog counts host time, so a starved kicker would rightly trip it).
        assert control.setWatchdog(4.0)
        assert sim_rig.faults.status()["watchdog_hz"] == 4.0
        trips = sim_rig.faults.status()["watchdog_trips"]
        kicked = time.monotonic()
        last_kick = kicked
        while last_kick - kicked < 0.75:  # three timeouts of kicks, never 0.25 s quiet
            last_kick = time.monotonic()
            control.kickWatchdog()
            time.sleep(0.01)
        assert control.isProgramRunning()
        assert sim_rig.faults.status()["watchdog_trips"] == trips
        wait_until(
            lambda: sim_rig.faults.status()["watchdog_trips"] == trips + 1, what="the watchdog to trip"
        )
        assert time.monotonic() - last_kick >= 0.25  # not before its timeout (load only adds to it)
        status = sim_rig.faults.status()
        assert status["runtime_state"] == 1 and status["watchdog_hz"] is None
        # The program uploaded again starts without a watchdog until one is set.
        assert control.reuploadScript()
        wait_until(control.isProgramRunning, what="the uploaded program to run")
        time.sleep(0.3)  # quiet for longer than the old timeout: the behaviour under test
        assert control.isProgramRunning() and sim_rig.faults.status()["watchdog_trips"] == trips + 1
    finally:
        control.stopScript()
        control.disconnect()
