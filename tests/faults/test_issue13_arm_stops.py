"""The arm always stops (issue 13, items 1 and "the arm stops, whatever happens to our process").

`slipkit run` drives a long stroke on a rig started here; mid-stroke the test kills the process
driving the arm — the CLI with SIGKILL, SIGSEGV or SIGTERM, the arm process the CLI supervises
with SIGKILL, or both at once — and reads the emulated arm's ground truth from the rig's world
feed (the simulation's own TCP twist and contact force, stamped on this machine's clock; nothing
of slipkit's is in that path). The TCP must be at rest within 100 ms of the kill (the controller's
watchdog, the last line when both processes die at once, within its 100 ms plus braking), and the
contact force must not rise.

Item 1 (an RTDE stall of ≥ 0.6 s killed `record` and `run` with SIGSEGV) is replayed with a 1 s
stall through the rig's fault port: both commands survive, the trial file is valid, and `run`
ends the maneuver as a lost link with the arm stopped.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from schemas import topics
from schemas.trial import TrialReader
from sim.feed import FeedClient, WorldSample
from sim.launcher import SimRig
from slipkit.devices import sim_ft300_url
from tests.faults.procs import ROOT
from tests.partial import flushed
from tests.wait import wait_until as wait_for_state

MS = 1_000_000
AT_REST_MPS = 1e-4
STROKE_MPS = 0.05
#: One long stroke: ~1.6 s at 5 cm/s, so the kill lands mid-stroke.
PLAN = """
name = "stop"
surfaces = ["planar"]
forces = [5.0]
repeats = 1

[output]
directory = "out"

[rig]
robot = "{robot}"
takktile = "{takktile}"
start_pose = [0.40, -0.30, 0.205, 3.141592653589793, 0.0, 0.0]

[rig.safety]
workspace_min_m = [0.20, -0.50, 0.17]
workspace_max_m = [0.60, -0.10, 0.45]

[rig.force]
approach_speed_mps = 0.01

[rig.force_sensor]  # the rig's emulated FT300 and its true mounting (sim.rig_ft300)
url = "{ft300}"
tip_m = [0.0, 0.0, 0.075]
tool_mass_kg = 0.30
tool_cog_m = [0.0, 0.0, 0.030]

[[maneuvers]]
kind = "asterisk"
speeds = [{speed}]
directions = [0.0]
stroke_length_m = 0.08
accel_mps2 = 1.0
pause_before_s = 0.3
pause_turn_s = 0.1
pause_between_s = 0.1
pause_after_s = 0.3
"""


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[str]]]:
    started: list[subprocess.Popen[str]] = []
    yield started
    for proc in started:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def start_run(rig: SimRig, tmp_path: Path, procs: list[subprocess.Popen[str]]) -> subprocess.Popen[str]:
    plan = tmp_path / "plan.toml"
    ft300 = sim_ft300_url(rig.ft300_urcap_address)
    plan.write_text(
        PLAN.format(robot=rig.robot_url, takktile=rig.takktile_url, ft300=ft300, speed=STROKE_MPS)
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "slipkit", "run", str(plan), "--yes", "--out", str(tmp_path / "out")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,  # its own process group: "both at once" is one killpg
    )
    procs.append(proc)
    return proc


def tangential_mps(sample: WorldSample) -> float:
    return float(np.hypot(sample.tcp_twist[0], sample.tcp_twist[1]))


def speed_mps(sample: WorldSample) -> float:
    return float(np.linalg.norm(sample.tcp_twist[:3]))


def wait_until(feed: FeedClient, proc: subprocess.Popen[str], ok: Callable[[WorldSample], bool],
               timeout_s: float = 60.0) -> WorldSample:  # fmt: skip
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        sample = feed.latest()
        if sample is not None and ok(sample):
            return sample
        time.sleep(0.002)
    raise AssertionError("the rig never reached the awaited state")


def arm_process(cli_pid: int) -> int:
    """The arm process the CLI supervises (`python -m maneuvers.arm_link`)."""
    out = subprocess.run(["pgrep", "-P", str(cli_pid), "-f", "maneuvers.arm_link"],
                         capture_output=True, text=True, check=False)  # fmt: skip
    pids = [int(p) for p in out.stdout.split()]
    assert len(pids) == 1, f"expected one arm process under {cli_pid}, found {pids}"
    return pids[0]


def stop_after_kill(feed: FeedClient, killed_ns: int) -> tuple[float, float]:
    """(ms from the kill until the TCP rests, how far the contact force rose after the kill above
    its largest value in the 0.2 s before it) from the world feed; waits until the arm has rested
    for 0.3 s."""
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        history = feed.history(killed_ns - 200 * MS)
        before = [s.normal_force_n for s in history if s.stamp_ns <= killed_ns]
        after = [s for s in history if s.stamp_ns > killed_ns]
        rest = next((s for s in after if speed_mps(s) < AT_REST_MPS), None)
        if before and rest is not None and after[-1].stamp_ns - rest.stamp_ns > 300 * MS:
            rise = max(s.normal_force_n for s in after) - max(before)
            return (rest.stamp_ns - killed_ns) / MS, rise
        time.sleep(0.02)
    raise AssertionError("the arm was still moving 3 s after the kill")


def mid_stroke(feed: FeedClient, proc: subprocess.Popen[str]) -> WorldSample:
    return wait_until(feed, proc, lambda s: s.in_contact and tangential_mps(s) > 0.8 * STROKE_MPS)


#: (whom to kill, with what, how soon the TCP must rest [ms], how far the force may rise [N])
KILLS = {
    "cli-sigkill": ("cli", signal.SIGKILL, 100.0, 0.5),
    "cli-sigsegv": ("cli", signal.SIGSEGV, 100.0, 0.5),
    "cli-sigterm": ("cli", signal.SIGTERM, 100.0, 0.5),
    "arm-sigkill": ("arm", signal.SIGKILL, 100.0, 0.5),
    # Both at once: only the controller's watchdog is left (0.1 s of the last command, which
    # carries the force PID's last height correction) plus its braking.
    "both-sigkill": ("group", signal.SIGKILL, 200.0, 1.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(KILLS))
def test_killing_the_driver_mid_stroke_stops_the_arm(
    make_sim_rig: Callable[..., SimRig], tmp_path: Path, procs: list[subprocess.Popen[str]], case: str
) -> None:
    target, sig, budget_ms, rise_limit_n = KILLS[case]
    rig = make_sim_rig(lifetime_s=120)
    proc = start_run(rig, tmp_path, procs)
    with FeedClient(*rig.feed_address) as feed:
        mid_stroke(feed, proc)
        arm_pid = arm_process(proc.pid) if target == "arm" else None
        killed_ns = time.monotonic_ns()
        if arm_pid is not None:
            os.kill(arm_pid, sig)
        elif target == "cli":
            os.kill(proc.pid, sig)
        else:
            os.killpg(proc.pid, sig)
        stopped_ms, rise_n = stop_after_kill(feed, killed_ns)
    print(f"{target} {sig.name}: at rest {stopped_ms:.1f} ms after the kill, force rise {rise_n:+.2f} N")
    assert stopped_ms <= budget_ms, f"the TCP came to rest {stopped_ms:.0f} ms after the kill"
    assert rise_n <= rise_limit_n, f"the contact force rose {rise_n:.2f} N after the kill"
    proc.wait(timeout=30)
    if target == "arm":
        _, err = proc.communicate()
        assert proc.returncode != 0
        assert "lost" in err and "Traceback" not in err, err
    status = rig.faults.status()
    assert status["runtime_state"] != 2 or status["motion_mode"] in ("idle", "stop"), status


@pytest.mark.slow
def test_a_one_second_stall_mid_stroke_stops_the_arm_and_run_survives(
    make_sim_rig: Callable[..., SimRig], tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    rig = make_sim_rig(lifetime_s=120)
    proc = start_run(rig, tmp_path, procs)
    with FeedClient(*rig.feed_address) as feed:
        mid_stroke(feed, proc)
        stalled_ns = time.monotonic_ns()
        rig.faults.stall(1.0)
        # The envelope calls a 0.25 s silence a lost link and stops the program via the dashboard.
        stopped_ms, _ = stop_after_kill(feed, stalled_ns)
    print(f"1 s stall: at rest {stopped_ms:.1f} ms after it began")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode > 0, (proc.returncode, err)  # a clean failure, not a signal (SIGSEGV: -11)
    assert "Traceback" not in err, err
    assert stopped_ms <= 250 + 100, f"the TCP came to rest {stopped_ms:.0f} ms after the stall began"
    aborted = list((tmp_path / "out" / "aborted").glob("*.mcap"))
    assert len(aborted) == 1, (out, err)
    with TrialReader(aborted[0]) as reader:
        assert reader.finished
    assert rig.alive


@pytest.mark.slow
def test_a_one_second_stall_mid_record_is_a_gap_not_a_crash(
    make_sim_rig: Callable[..., SimRig], tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    rig = make_sim_rig(lifetime_s=60)
    args = ["record", str(tmp_path), "--robot", rig.robot_url, "--takktile", rig.takktile_url,
            "--duration", "4", "--trial", "stalled"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "slipkit", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)  # fmt: skip
    procs.append(proc)
    partial, scratch = tmp_path / "stalled.mcap.partial", tmp_path / "so-far.mcap"

    def recording() -> bool:  # a second of it (100 Hz) before the stall, which then falls mid-trial
        assert proc.poll() is None, proc.communicate()
        return flushed(partial, scratch, topics.ROBOT_STATE) >= 100

    wait_for_state(recording, what="a second of /robot/state in the recording", timeout=60, poll_s=0.1)
    rig.faults.stall(1.0)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, (proc.returncode, err)
    with TrialReader(tmp_path / "stalled.mcap") as reader:
        assert reader.finished
        robot = reader.frame("/robot/state")["controller_time_s"].to_numpy()
    steps = np.diff(robot)
    assert steps.max() >= 0.9, "the stall should show as a gap in /robot/state"
    assert robot[-1] - robot[0] >= 3.0  # and the stream went on after it
