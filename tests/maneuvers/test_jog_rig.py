"""The jogger on the simulated rig through the real ur-rtde client, as the console drives it: the
arm process (`ArmLink`, as `slipkit run` opens it) with the force read from the rig's FT300.

What the arm did is read beside slipkit, never through it: the rig's world feed (the simulation's
own TCP twist and true contact force, stamped on this machine's clock) and a second ur-rtde
receive interface of the test's own (the controller's `actual_TCP_speed`). The controller's
`actual_TCP_force` is a CB3's joint-current estimate (σ 3.3 N, `maneuvers.force_sources`): too
coarse to bound a 10 N limit, so the force bound is checked on the world's true force.

Run as ``python -m tests.maneuvers.test_jog_rig HOST FT300_HOST FT300_PORT MODE`` it is the
console process that the kill tests end mid-jog.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from types import FrameType

import numpy as np
import pytest
import rtde_receive

from maneuvers.arm import Arm
from maneuvers.arm_link import ArmLink, ArmLinkConfig
from maneuvers.executor import ExecutorConfig
from maneuvers.jog import Jogger, JogStatus
from maneuvers.safety import SafetyLimits
from maneuvers.sensor_arm import SensorArm
from sim.feed import FeedClient, WorldSample
from sim.launcher import SimRig
from slipkit.commands.run import SIM_START_POSE
from slipkit.devices import open_ft300, sim_ft300_mount, sim_ft300_url
from tests.cli import ROOT
from tests.wait import wait_until

MS = 1_000_000
DOWN = (0.0, 0.0, -1.0)
UP = (0.0, 0.0, 1.0)
PLUS_X = (1.0, 0.0, 0.0)
KEY_REPEAT_S = 0.03  # a terminal's key-repeat interval (25-40 Hz)
AT_REST_MPS = 1e-4  # the fault suite's bound (tests/faults/test_issue13_arm_stops.py)
LIMITS = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(0.6, -0.1, 0.45))
EXECUTOR = ExecutorConfig(safety=LIMITS)


@contextlib.contextmanager
def console_arm(host: str, ft300: tuple[str, int]) -> Iterator[SensorArm]:
    """The arm as the console gets it: ur-rtde in the arm process (`_connected_arm` in `slipkit
    run`), the force from the wrist sensor (a campaign's `SensorArm`)."""
    link = ArmLink(ArmLinkConfig(host=host))
    link.connect()
    try:
        with open_ft300(sim_ft300_url(ft300), sim_ft300_mount()) as sensor:
            yield SensorArm(link, sensor)
    finally:
        link.close()


def to_start(arm: Arm) -> None:
    """moveL to the start pose (5 mm above the plane), rest there and zero the force."""
    assert arm.move(SIM_START_POSE, 0.1, 0.5)

    def arrived() -> bool:
        state = arm.read()
        near = np.linalg.norm(np.subtract(state.tcp_pose[:3], SIM_START_POSE[:3])) < 2e-4
        return bool(near and np.linalg.norm(state.tcp_speed[:3]) < AT_REST_MPS)

    wait_until(arrived, what="the arm at the start pose", timeout=10.0)
    assert arm.zero_force_sensor()


@contextlib.contextmanager
def receiver(rig: SimRig) -> Iterator[object]:
    receive = rtde_receive.RTDEReceiveInterface(rig.robot_host)
    try:
        yield receive
    finally:
        receive.disconnect()


def rtde_speed(receive: object) -> float:
    return float(np.linalg.norm(receive.getActualTCPSpeed()[:3]))  # type: ignore[attr-defined]


def speed(sample: WorldSample) -> float:
    return float(np.linalg.norm(sample.tcp_twist[:3]))


def rested_at(feed: FeedClient, since_ns: int, settle_s: float = 0.2, timeout_s: float = 3.0) -> WorldSample:
    """The first world sample after `since_ns` from which the TCP stayed at rest for `settle_s`."""
    deadline = time.monotonic() + timeout_s
    while True:  # read once more after the deadline: a pause of this process is not the arm moving
        late = time.monotonic() > deadline
        after = feed.history(since_ns)
        moving = [i for i, s in enumerate(after) if speed(s) >= AT_REST_MPS]
        first = moving[-1] + 1 if moving else 0
        if first < len(after) and after[-1].stamp_ns - after[first].stamp_ns > settle_s * 1e9:
            return after[first]
        if late:
            break
        time.sleep(0.01)
    raise AssertionError(f"the arm was still moving {timeout_s:g} s later")


def hold_until(
    jog: Jogger, direction: tuple[float, float, float], done: str, timeout_s: float = 10.0
) -> JogStatus:
    """Hold at the key-repeat rate until the status says `done` ("lift_only", "not jogging")."""
    seen: list[JogStatus] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert jog.hold(direction)
        status = jog.status()
        seen.append(status)
        if (done == "lift_only" and status.lift_only) or (
            done == "stopped" and status.reason and not status.jogging
        ):
            return status
        time.sleep(KEY_REPEAT_S)
    raise AssertionError(f"holding {direction} never reached {done}; last status {seen[-1]}")


def test_jogging_down_reports_contact_and_stops_under_the_force_limit(sim_rig: SimRig) -> None:
    with (
        FeedClient(*sim_rig.feed_address) as feed,
        console_arm(sim_rig.robot_host, sim_rig.ft300_urcap_address) as arm,
        receiver(sim_rig) as receive,
    ):
        to_start(arm)
        with Jogger(arm, EXECUTOR) as jog:
            started = time.monotonic_ns()
            contact_seen = []
            deadline = time.monotonic() + 10.0
            while not jog.status().lift_only:  # the key held down until the jogger stops it
                assert time.monotonic() < deadline, jog.status()
                assert jog.hold(DOWN)
                contact_seen.append(jog.status().contact)
                time.sleep(KEY_REPEAT_S)
            stopped = jog.status()
            stopped_ns = time.monotonic_ns()
            assert stopped.reason.startswith("force limit: "), stopped
            assert any(contact_seen), "contact was never reported before the stop"
            # The operator keeps pressing: refused, the arm stays put.
            for _ in range(10):
                assert jog.hold(DOWN)
                time.sleep(KEY_REPEAT_S)
            rest = rested_at(feed, stopped_ns)
            pressed = feed.history(started)
            peak = max(s.normal_force_n for s in pressed)
            assert rtde_speed(receive) < AT_REST_MPS
            assert jog.status().lift_only
            # Lifting off is allowed, and ends the force stop once out of contact.
            for _ in range(30):
                assert jog.hold(UP)
                time.sleep(KEY_REPEAT_S)
            up = jog.status()
    final = feed.latest()
    assert final is not None
    print(
        f"jog down: stopped at {stopped.normal_force_n:.2f} N (jogger), true peak {peak:.2f} N, "
        f"at rest {(rest.stamp_ns - stopped_ns) / MS:.0f} ms after the status said so"
    )
    # The true force, not the sensor's: the press limit counts the FT300's reading lag, so the
    # fingertip never passes the limit itself.
    assert peak <= EXECUTOR.safety.max_force_n, f"pressed {peak:.2f} N"
    assert not up.lift_only and not up.contact
    assert final.normal_force_n < 0.1 and final.tcp_pose[2] > rest.tcp_pose[2] + 0.002


def test_a_lapsed_hold_stops_the_arm_at_the_dead_man_timeout(sim_rig: SimRig) -> None:
    with (
        FeedClient(*sim_rig.feed_address) as feed,
        console_arm(sim_rig.robot_host, sim_rig.ft300_urcap_address) as arm,
        receiver(sim_rig) as receive,
    ):
        to_start(arm)
        with Jogger(arm, EXECUTOR) as jog:
            for _ in range(10):
                assert jog.hold(PLUS_X)
                time.sleep(KEY_REPEAT_S)
            assert jog.hold(PLUS_X)  # the last key-repeat: the console hangs here
            last_ns = time.monotonic_ns()
            time.sleep(0.15)
            moving_mps = rtde_speed(receive)
            rest = rested_at(feed, last_ns)
            status = jog.status()
            after_mps = rtde_speed(receive)
    stopped_ms = (rest.stamp_ns - last_ns) / MS
    print(f"dead-man: at rest {stopped_ms:.0f} ms after the last renewal (timeout 250 ms)")
    assert moving_mps == pytest.approx(0.005, rel=0.1)  # still going before the timeout
    # The timeout, a cycle to see it and one for the stop to act, braking (2.5 ms), 50 ms of slack.
    assert 240.0 <= stopped_ms <= 250.0 + 16.0 + 2.5 + 50.0
    assert status.reason == "dead-man: the hold was not renewed within 0.25 s"
    assert after_mps < AT_REST_MPS


def test_a_hold_towards_the_workspace_boundary_stops_inside_it(sim_rig: SimRig) -> None:
    edge_m = SIM_START_POSE[0] + 0.004
    limits = SafetyLimits(workspace_min_m=(0.2, -0.5, 0.17), workspace_max_m=(edge_m, -0.1, 0.45))
    with (
        FeedClient(*sim_rig.feed_address) as feed,
        console_arm(sim_rig.robot_host, sim_rig.ft300_urcap_address) as arm,
        receiver(sim_rig) as receive,
    ):
        to_start(arm)
        with Jogger(arm, limits) as jog:
            started = time.monotonic_ns()
            status = hold_until(jog, PLUS_X, "stopped", timeout_s=5.0)  # at 5 mm/s: ~0.8 s
            stopped_ns = time.monotonic_ns()
            for _ in range(10):  # held on: refused
                assert jog.hold(PLUS_X)
                time.sleep(KEY_REPEAT_S)
            rested_at(feed, stopped_ns)
            furthest = max(s.tcp_pose[0] for s in feed.history(started))
            actual = receive.getActualTCPPose()  # type: ignore[attr-defined]
            after_mps = rtde_speed(receive)
    print(f"workspace: stopped {(edge_m - furthest) * 1e3:.2f} mm inside the box")
    assert status.reason.startswith("would leave the workspace: x = "), status
    assert edge_m - 0.001 < furthest <= edge_m
    assert actual[0] <= edge_m
    assert after_mps < AT_REST_MPS


# ---- the console process killed mid-jog -------------------------------------------------------


def console(host: str, ft300_host: str, ft300_port: int, mode: str) -> None:
    """A console's jog loop: hold +z at the key-repeat rate until killed. `mode` "handled" ends
    on SIGHUP as a console should (stop, then exit through the jogger's close)."""
    # A console dies of a hang-up unless it handles it: undo a SIG_IGN inherited from the test
    # run's own parents (nohup), which would keep this process jogging.
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    with console_arm(host, (ft300_host, ft300_port)) as arm:
        to_start(arm)
        with Jogger(arm, EXECUTOR) as jog:
            if mode == "handled":

                def hang_up(signum: int, frame: FrameType | None) -> None:
                    jog.stop()
                    raise SystemExit(0)

                signal.signal(signal.SIGHUP, hang_up)
            assert isinstance(arm.arm, ArmLink)
            print(f"jogging {arm.arm.pid}", flush=True)
            while True:
                jog.hold(UP)
                time.sleep(KEY_REPEAT_S)


#: (what the test does to the console, the signal, how soon the TCP must rest [ms])
KILLS = {
    # The arm process sees its parent's socket close: speedStop at 10 m/s², the dashboard's stop.
    "sighup": ("console", signal.SIGHUP, "default", 100.0),
    "sigkill": ("console", signal.SIGKILL, "default", 100.0),
    # The console's own SIGHUP handler: stop, then close the jogger.
    "sighup-handled": ("console", signal.SIGHUP, "handled", 100.0),
    # Console and arm process at once: only the controller's watchdog (0.1 s) is left.
    "group-sigkill": ("group", signal.SIGKILL, "default", 200.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(KILLS))
def test_a_console_killed_mid_jog_leaves_the_arm_stopped(sim_rig: SimRig, case: str) -> None:
    target, sig, mode, budget_ms = KILLS[case]
    ft_host, ft_port = sim_rig.ft300_urcap_address
    command = [
        sys.executable,
        "-m",
        "tests.maneuvers.test_jog_rig",
        sim_rig.robot_host,
        ft_host,
        str(ft_port),
        mode,
    ]
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    try:
        with FeedClient(*sim_rig.feed_address) as feed, receiver(sim_rig) as receive:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            assert line.startswith("jogging "), (line, proc.stderr.read() if proc.stderr else "")
            arm_pid = int(line.split()[1])
            wait_until(lambda: rtde_speed(receive) > 0.004, what="the arm jogging", timeout=10.0)
            assert receive.getActualTCPSpeed()[2] > 0  # type: ignore[attr-defined]
            killed_ns = time.monotonic_ns()
            if target == "group":
                os.killpg(proc.pid, sig)
            else:
                os.kill(proc.pid, sig)
            try:
                rest = rested_at(feed, killed_ns)
            except AssertionError as exc:  # seen once in CI: say what the arm process and rig did
                proc.kill()
                _, err = proc.communicate(timeout=10.0)
                speeds = [round(speed(s) * 1e3, 2) for s in feed.history(killed_ns)[-20:]]
                status = sim_rig.faults.status()
                raise AssertionError(
                    f"{exc}; the last speeds (mm/s) {speeds}; rig {status}; the console's and arm "
                    f"process's stderr:\n{err}"
                ) from exc
            proc.wait(10.0)
            wait_until(lambda: not _alive(arm_pid), what="the arm process gone", timeout=10.0)
            wait_until(lambda: sim_rig.faults.status()["runtime_state"] == 1, what="the program stopped",
                       timeout=5.0)  # fmt: skip
            after_mps = rtde_speed(receive)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10.0)
    stopped_ms = (rest.stamp_ns - killed_ns) / MS
    print(f"{case}: at rest {stopped_ms:.1f} ms after the signal")
    assert proc.returncode == (0 if mode == "handled" else -sig), proc.stderr.read() if proc.stderr else ""
    assert stopped_ms <= budget_ms
    assert after_mps < AT_REST_MPS


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (reaped by init soon) counts as gone: it runs no code.
    with contextlib.suppress(OSError), open(f"/proc/{pid}/stat") as stat:
        return stat.read().split(")")[-1].split()[0] != "Z"
    return True


if __name__ == "__main__":
    console(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4])
