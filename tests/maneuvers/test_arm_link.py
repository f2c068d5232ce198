"""The arm process (`maneuvers.arm_link`): the real ur-rtde client in a child, on the simulated rig."""

from __future__ import annotations

import os
import signal
import time

import pytest

from maneuvers.arm import ArmState, UrArm, dashboard_stop
from maneuvers.arm_link import ArmLink, ArmLinkConfig
from maneuvers.errors import ArmConnectionError
from sim.launcher import SimRig


def test_calls_reach_the_arm_and_an_abandoned_call_never_answers_the_next(sim_rig: SimRig) -> None:
    with ArmLink(ArmLinkConfig(host=sim_rig.robot_host)) as link:
        link.prepare()
        assert sim_rig.faults.status()["watchdog_hz"] == 10.0
        state = link.read()
        assert isinstance(state, ArmState) and state.connected and state.program_running
        fresh = link.read_new(state.controller_time_s, time.monotonic_ns() + 100_000_000, 0.0002)
        assert fresh.controller_time_s > state.controller_time_s
        # A call cut short (Ctrl-C between sending and reading): its reply is still on its way.
        assert link._conn is not None
        link._seq += 1
        link._conn.send((link._seq, "zero_force_sensor", ()))
        assert isinstance(link.read(), ArmState)  # not the zeroing's True
        assert link.speed([0.0] * 6, 1.0) is True
        assert link.stop(2.0) is True


def test_a_dead_arm_process_is_a_lost_link_and_the_dashboard_still_stops(sim_rig: SimRig) -> None:
    link = ArmLink(ArmLinkConfig(host=sim_rig.robot_host))
    link.connect()
    try:
        assert link.pid is not None
        os.kill(link.pid, signal.SIGKILL)
        with pytest.raises(ArmConnectionError, match=r"arm process ended \(killed by signal 9\)"):
            link.read()
        assert link.pid is None  # the child was reaped
        assert link.halt()  # the dashboard, from this process
    finally:
        link.close()
    assert sim_rig.faults.status()["runtime_state"] == 1


def test_an_unreachable_controller_is_one_clear_error() -> None:
    link = ArmLink(ArmLinkConfig(host="127.0.0.254", connect_timeout_s=20.0))
    with pytest.raises(ArmConnectionError, match=r"Could not connect to the UR controller at 127\.0\.0\.254"):
        link.connect()
    assert link.pid is None


def test_config_is_validated() -> None:
    with pytest.raises(ArmConnectionError, match="call_timeout_s"):
        ArmLinkConfig(host="h", call_timeout_s=0)


@pytest.mark.slow
def test_preparing_right_after_a_dashboard_stop_restarts_the_program_and_arms_the_watchdog(
    sim_rig: SimRig,
) -> None:
    """Between trials the program stops (the watchdog, or the dashboard as here) while RTDE's
    runtime state may still say it plays: preparing must bring it back, never fail on the stale
    state (a campaign once ended a trial with "refused to arm the RTDE watchdog")."""
    arm = UrArm(sim_rig.robot_host)
    arm.connect()
    try:
        for _ in range(5):
            assert dashboard_stop(sim_rig.robot_host, 2.0)
            arm.prepare()  # at once: the runtime state may not have caught up yet
            assert sim_rig.faults.status()["runtime_state"] == 2  # playing again
            assert arm.speed([0.0] * 6, 1.0)
    finally:
        arm.close()
