"""ur-rtde's control interface against the emulated controller: motion, force mode, safety."""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import rtde_control
import rtde_receive

from sim.controller.commands import REALTIME, Cmd
from sim.controller.ft_sensor import E_SERIES_ESTIMATE, ForceEstimateSpec
from sim.controller.script_runtime import parse_register_offset
from sim.feed import FeedClient, WorldSample
from sim.launcher import SimRig
from tests.conftest import SimRigPool
from tests.wait import wait_until

HOME = [0.40, -0.30, 0.25, math.pi, 0.0, 0.0]
SURFACE_Z = 0.200


Arm = tuple[SimRig, rtde_control.RTDEControlInterface, rtde_receive.RTDEReceiveInterface]


@contextmanager
def interfaces(rig: SimRig) -> Iterator[tuple[rtde_control.RTDEControlInterface,
                                             rtde_receive.RTDEReceiveInterface]]:  # fmt: skip
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    control = rtde_control.RTDEControlInterface(rig.robot_host)
    try:
        yield control, receive
    finally:
        # Disconnect before the rig goes: ur-rtde's control reconnect loop can crash.
        control.stopScript()
        control.disconnect()
        receive.disconnect()


def _arm(pool: SimRigPool, controller: str) -> Iterator[Arm]:
    rig = pool.get(controller=controller, surface="planar")
    rig.faults.reset()
    with interfaces(rig) as (control, receive):
        yield rig, control, receive


@pytest.fixture(scope="module")
def _cb3_arm(sim_rig_pool: SimRigPool) -> Iterator[Arm]:
    yield from _arm(sim_rig_pool, "cb3")


@pytest.fixture(scope="module")
def _eseries_arm(sim_rig_pool: SimRigPool) -> Iterator[Arm]:
    yield from _arm(sim_rig_pool, "e-series")


def _reset(arm: Arm) -> Arm:
    rig, control, receive = arm
    rig.faults.reset()
    wait_until(lambda: receive.getActualTCPPose()[:3] == pytest.approx(HOME[:3]), what="the arm at home")
    wait_until(control.isProgramRunning, what="the control script running")
    return arm


@pytest.fixture
def cb3_arm(_cb3_arm: Arm) -> Arm:
    """The shared CB3 rig with control and receive interfaces, arm reset to home."""
    return _reset(_cb3_arm)


@pytest.fixture
def eseries_arm(_eseries_arm: Arm) -> Arm:
    """The shared e-Series rig with control and receive interfaces, arm reset to home."""
    return _reset(_eseries_arm)


# Durations below are the controller's own (its RTDE `timestamp`), not the host's: a starved
# emulator steps its missed cycles late, so a wall-clock sleep holds an unknown number of them.


def snapshot(receive: rtde_receive.RTDEReceiveInterface) -> tuple[float, list[float], list[float]]:
    """(controller time, TCP pose, TCP speed) of one controller sample: each getter reads the
    newest package, so read again until the timestamp did not change in between."""
    while True:
        stamp = receive.getTimestamp()
        pose, speed = receive.getActualTCPPose(), receive.getActualTCPSpeed()
        if receive.getTimestamp() == stamp:
            return stamp, pose, speed


def at_rest(receive: rtde_receive.RTDEReceiveInterface) -> tuple[float, list[float], list[float]] | None:
    """The first `snapshot` with the TCP at rest, or None."""
    now = snapshot(receive)
    return now if now[2] == pytest.approx([0.0] * 6, abs=1e-9) else None


def wait_controller_s(receive: rtde_receive.RTDEReceiveInterface, seconds: float, since: float) -> float:
    """Wait until the controller's clock reads `since + seconds`; its time then."""
    now: float = wait_until(
        lambda: (t := receive.getTimestamp()) >= since + seconds and t, what=f"{seconds} s of controller time"
    )
    return now


def test_control_interface_uploads_and_starts_the_script(eseries_arm: Arm) -> None:
    rig, control, receive = eseries_arm
    assert control.isConnected()
    assert control.isProgramRunning()
    wait_until(lambda: receive.getRuntimeState() == 2, what="runtime state PLAYING")
    status = rig.faults.status()
    assert status["program_bytes"] > 10_000 and status["register_offset"] == 0


def test_stop_script_stops_the_program(make_sim_rig: Callable[..., SimRig]) -> None:
    rig = make_sim_rig()
    with interfaces(rig) as (control, _receive):
        assert control.isProgramRunning()
    wait_until(lambda: rig.faults.status()["runtime_state"] == 1, what="runtime state STOPPED")


def test_movel_sync_and_async_reach_the_target(cb3_arm: Arm) -> None:
    _rig, control, receive = cb3_arm
    target = [0.45, -0.28, 0.24, math.pi, 0.0, 0.0]
    assert control.moveL(target, 0.25, 1.2)
    assert receive.getActualTCPPose()[:3] == pytest.approx(target[:3], abs=1e-4)
    assert control.isSteady()
    assert control.moveL(HOME, 0.25, 1.2, True)
    assert control.getAsyncOperationProgress() >= 0  # async returns before the move ends: running
    wait_until(lambda: control.getAsyncOperationProgress() < 0, what="the async move to finish")
    assert receive.getActualTCPPose()[:3] == pytest.approx(HOME[:3], abs=1e-4)


def test_speedl_ramps_to_the_commanded_twist_and_speedstop_stops(eseries_arm: Arm) -> None:
    _rig, control, receive = eseries_arm
    z0 = receive.getActualTCPPose()[2]
    assert control.speedL([0.0, 0.01, -0.02, 0.0, 0.0, 0.0], 0.5, 0.0)
    wait_until(
        lambda: receive.getActualTCPSpeed()[2] == pytest.approx(-0.02, abs=1e-6), what="-0.02 m/s in z"
    )
    t_a, pose_a, speed_a = snapshot(receive)
    assert speed_a[1] == pytest.approx(0.01, abs=1e-6)
    assert z0 - pose_a[2] >= 0.0004 - 1e-5  # the ramp alone: v^2 / 2a at 0.5 m/s^2
    wait_controller_s(receive, 0.2, since=t_a)
    t_b, pose_b, speed_b = snapshot(receive)
    assert speed_b[2] == pytest.approx(-0.02, abs=1e-6)
    assert pose_b[2] - pose_a[2] == pytest.approx(-0.02 * (t_b - t_a), abs=1e-5)  # v x controller time
    assert control.speedStop(2.0)  # returns once stopped; the receive thread may be a package behind
    t_c, pose_c, _ = wait_until(lambda: at_rest(receive), what="the arm at rest")
    # Braking at 2 m/s^2 covers v^2 / 2a = 0.1 mm, after whatever the controller ran at speed
    # until the stop arrived (no longer than until it had stopped).
    braking_m = pose_b[2] - pose_c[2]
    assert 0.0001 - 1e-5 <= braking_m <= 0.0001 + 0.02 * (t_c - t_b) + 1e-5


def test_servol_tracks_a_moving_target(eseries_arm: Arm) -> None:
    _rig, control, receive = eseries_arm
    pose = list(HOME)
    for _ in range(50):
        pose[0] += 0.0004
        assert control.servoL(pose, 0.5, 0.5, 0.002, 0.05, 300)
        time.sleep(0.002)  # a 500 Hz stream of set points
    wait_until(
        lambda: receive.getActualTCPPose()[0] == pytest.approx(pose[0], abs=5e-4),
        what="the arm at the target",
    )
    assert control.servoStop()


def press_with_force_mode(control: rtde_control.RTDEControlInterface, force_n: float) -> bool:
    above = [0.40, -0.30, SURFACE_Z + 0.004, math.pi, 0.0, 0.0]
    return bool(
        control.moveL(above, 0.25, 1.2)
        and control.zeroFtSensor()
        and control.forceMode(
            [0.0] * 6, [0, 0, 1, 0, 0, 0], [0.0, 0.0, -force_n, 0, 0, 0], 2, [0.1, 0.1, 0.05, 1.0, 1.0, 1.0]
        )
    )


def estimate_readings(receive: rtde_receive.RTDEReceiveInterface, seconds: float = 0.3) -> list[float]:
    """actual_TCP_force z over `seconds` of controller time, polled every 5 ms; one reading per
    controller sample (a starved poll sees the same sample twice: not an independent reading)."""
    readings: dict[float, float] = {}
    start = receive.getTimestamp()
    while (stamp := receive.getTimestamp()) < start + seconds:
        force = receive.getActualTCPForce()[2]
        if receive.getTimestamp() == stamp:
            readings.setdefault(stamp, force)
        time.sleep(0.005)
    return list(readings.values())


def in_contact(feed: FeedClient) -> WorldSample | None:
    """The feed's newest sample if the fingertip touches in it."""
    sample = feed.latest()
    return sample if sample is not None and sample.in_contact else None


def between(samples: list[WorldSample], start_s: float, end_s: float) -> list[WorldSample]:
    """The feed's samples from controller time `start_s` to `end_s`."""
    return [s for s in samples if start_s <= s.controller_time_s <= end_s]


def drift_bound_n(spec: ForceEstimateSpec, seconds_since_zero: float) -> float:
    """3 sigma of how far the estimate's bias wanders from its zero in that time (an OU process)."""
    sigma = spec.force_accuracy_n / 3
    return 3 * sigma * math.sqrt(2 * (1 - math.exp(-seconds_since_zero / spec.drift_tau_s)))


@pytest.mark.slow
@pytest.mark.parametrize("surface", ["planar", "sphere", "cylinder-x", "cylinder-y"])
def test_force_mode_settles_at_the_commanded_force(surface: str, make_sim_rig: Callable[..., SimRig]) -> None:
    """The controller regulates its own estimate; the true force is off by the estimate's error."""
    rig = make_sim_rig(controller="e-series", surface=surface)
    spec = E_SERIES_ESTIMATE
    with interfaces(rig) as (control, receive), rig.feed() as feed:
        assert press_with_force_mode(control, 5.0)
        zeroed_at = receive.getTimestamp()  # no later than the zeroing: the drift bound holds
        touched = wait_until(lambda: in_contact(feed), what="contact")
        assert touched is not None
        since = wait_controller_s(receive, 0.5, since=touched.controller_time_s)  # settled
        readings = estimate_readings(receive)
        until = receive.getTimestamp()
        wait_until(lambda: feed.latest().controller_time_s >= until, what="the feed to catch up")  # type: ignore[union-attr]
        during = between(feed.history(), since, until)
        elapsed_s = until - zeroed_at
        assert receive.getActualTCPPose()[2] < SURFACE_Z  # the rubber is indented
        assert control.forceModeStop()
    # Its estimate averages to the command, within the white noise's standard error ...
    noise_sigma = spec.force_precision_n / 3
    assert float(np.mean(readings)) == pytest.approx(5.0, abs=5 * noise_sigma / math.sqrt(len(readings)))
    # ... and the world's true force to the command within the bias's drift since zeroing.
    assert during and all(s.in_contact for s in during)
    true_force = float(np.mean([s.normal_force_n for s in during]))
    assert true_force == pytest.approx(5.0, abs=drift_bound_n(spec, elapsed_s) + 0.5)


def test_force_mode_slide_produces_kinetic_friction(cb3_arm: Arm) -> None:
    """The world's friction, read from the feed: the CB3's own estimate is too coarse to show it."""
    sim_rig, control, receive = cb3_arm
    with sim_rig.feed() as feed:
        assert press_with_force_mode(control, 5.0)
        wait_until(lambda: (s := feed.latest()) is not None and s.in_contact, what="contact")
        assert control.speedL([0.05, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5, 0.0)
        since = wait_controller_s(receive, 0.4, since=receive.getTimestamp())  # past the ramp
        until = wait_controller_s(receive, 0.5, since=since)
        speed = receive.getActualTCPSpeed()
        wait_until(lambda: feed.latest().controller_time_s >= until, what="the feed to catch up")  # type: ignore[union-attr]
        during = between(feed.history(), since, until)
    assert control.speedStop() and control.forceModeStop()
    assert speed[0] == pytest.approx(0.05, abs=1e-6)
    # Regulating on a ±10 N estimate, the CB3 presses unevenly (0 to 10 N for 5 N): the tip
    # sticks and slips (about half the samples slip), and the slipping ones show kinetic friction.
    slipping = [s for s in during if s.slipping_translational]
    assert len(slipping) >= 0.25 * len(during)
    ratios = [s.contact_wrench[0] / s.normal_force_n for s in slipping]
    assert -0.8 < float(np.median(ratios)) < -0.4  # mu_k ~ 0.6, opposing the motion


def test_protective_stop_makes_commands_fail_until_cleared(cb3_arm: Arm) -> None:
    sim_rig, control, receive = cb3_arm
    assert control.speedL([0.02, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5, 0.0)
    sim_rig.faults.protective_stop()
    wait_until(receive.isProtectiveStopped, what="the protective stop")
    wait_until(lambda: receive.getActualTCPSpeed()[0] == 0.0, what="the arm at rest")
    assert not control.moveL(HOME, 0.25, 1.2)
    assert not control.speedL([0.01, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5, 0.0)
    sim_rig.faults.clear_protective_stop()
    wait_until(lambda: not receive.isProtectiveStopped(), what="the protective stop cleared")
    wait_until(lambda: receive.getRuntimeState() == 2, what="runtime state PLAYING")
    # The control interface reads its own RTDE stream: on a loaded machine its view can trail this
    # receive interface's by a few packets and still show the stop, so it refuses at once; it must
    # accept within the deadline (moveL blocks until the move is done, then returns True).
    wait_until(
        lambda: control.moveL(HOME, 0.25, 1.2),
        what="moveL accepted after the clear",
        timeout=10.0,
        poll_s=0.05,
    )


def test_excessive_contact_force_raises_a_protective_stop(cb3_arm: Arm) -> None:
    _rig, control, receive = cb3_arm
    deep = [0.40, -0.30, SURFACE_Z - 0.012, math.pi, 0.0, 0.0]
    assert not control.moveL(deep, 0.1, 1.2)  # interrupted by the protective stop
    wait_until(receive.isProtectiveStopped, what="the protective stop to show in the state")
    assert receive.getActualTCPPose()[2] > deep[2]


def test_upper_range_registers_and_io_interface(make_sim_rig: Callable[..., SimRig]) -> None:
    import rtde_io

    rig = make_sim_rig(controller="e-series")
    iface = rtde_control.RTDEControlInterface
    flags = iface.FLAG_UPLOAD_SCRIPT | iface.FLAG_UPPER_RANGE_REGISTERS
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    control = rtde_control.RTDEControlInterface(rig.robot_host, -1.0, flags)
    io = rtde_io.RTDEIOInterface(rig.robot_host)
    try:
        assert rig.faults.status()["register_offset"] == 24
        assert control.moveL([0.40, -0.30, 0.28, math.pi, 0.0, 0.0], 0.25, 1.2)
        assert receive.getActualTCPPose()[2] == pytest.approx(0.28, abs=1e-4)
        assert io.setStandardDigitalOut(2, True)
        wait_until(lambda: receive.getActualDigitalOutputBits() == 4, what="digital output 2 set")
    finally:
        io.disconnect()
        control.stopScript()
        control.disconnect()
        receive.disconnect()


@pytest.mark.parametrize("controller", ["cb3", "e-series"])
def test_uploaded_script_matches_the_native_register_protocol(
    controller: str, make_sim_rig: Callable[..., SimRig], tmp_path: Path
) -> None:
    """Guards against ur-rtde drift: the commands we emulate are the ones its script handles."""
    capture = tmp_path / "rtde_control.script"
    rig = make_sim_rig(controller=controller, capture_script=capture)
    with interfaces(rig):
        pass
    program = capture.read_text()
    assert parse_register_offset(program) == 0
    for cmd in (Cmd.MOVEL, Cmd.FORCE_MODE, Cmd.FORCE_MODE_STOP, Cmd.ZERO_FT_SENSOR, Cmd.SPEEDL,
                Cmd.SPEED_STOP, Cmd.SERVO_STOP, Cmd.SERVOL, Cmd.STOPL, Cmd.IS_STEADY):  # fmt: skip
        assert re.search(rf"\bcmd == {int(cmd)}:", program), cmd.name
    realtime_line = next(line for line in program.splitlines() if "cmd == 24 or" in line)
    assert {int(n) for n in re.findall(r"cmd == (\d+)", realtime_line)} == REALTIME
    assert "write_output_integer_reg(0, 2)" in program  # done
    assert "write_output_integer_reg(0, 1)" in program  # ready
