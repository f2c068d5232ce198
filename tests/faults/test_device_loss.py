"""Devices lost mid-trial, end to end: `slipkit record` as a user runs it against a rig started here.

tests/recorder/test_record.py covers the same faults on a `RecordingSession` in-process; these
run the real command (argument parsing, the live supervisor, the timing report it prints) and
check the finished file, the printed counters and /diagnostics agree.

* RTDE: the rig's fault channel drops every RTDE connection, later stalls the stream.
* USB: `slipkit record` has no fault hook of its own and the emulated board lives inside the
  recording process, so a small wrapper starts the same command with a timer that calls the
  board's own `unplug()` / `replug()` (`sim.takktile_board.EmulatedTakkTileBackend`, the hardware
  seam under pyusb); nothing above the backend is replaced.
"""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from schemas import topics
from schemas.metadata import TimingReport
from schemas.trial import PARTIAL_SUFFIX, TrialReader
from sim.launcher import SimRig
from tests.faults.procs import ROOT, rigs_of
from tests.partial import flushed
from tests.wait import wait_until

DURATION_S = 3.5
MS = 1_000_000
#: The CLI with a timer on the emulated board: unplug at UNPLUG_AT_S after the board appears (it is
#: tared and the trial under way by then), replug REPLUG_AFTER_S later.
UNPLUGGING_CLI = textwrap.dedent(
    """
    import runpy, sys, threading, time
    import sim.takktile_board as board
    UNPLUG_AT_S, REPLUG_AFTER_S = float(sys.argv[1]), float(sys.argv[2])
    made = board.EmulatedTakkTileBackend.from_feed.__func__

    def from_feed(cls, *args, **kwargs):
        backend = made(cls, *args, **kwargs)
        def fault():
            time.sleep(UNPLUG_AT_S)
            backend.unplug()
            time.sleep(REPLUG_AFTER_S)
            backend.replug()
        threading.Thread(target=fault, daemon=True).start()
        return backend

    board.EmulatedTakkTileBackend.from_feed = classmethod(from_feed)
    sys.argv = ["slipkit", *sys.argv[3:]]
    runpy.run_module("slipkit", run_name="__main__")
    """
)


@pytest.fixture
def procs() -> Iterator[list[subprocess.Popen[str]]]:
    """Recording processes of a test, killed if it leaves them running."""
    started: list[subprocess.Popen[str]] = []
    yield started
    for proc in started:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def record(
    procs: list[subprocess.Popen[str]], prefix: list[str], out: Path, rig: SimRig
) -> subprocess.Popen[str]:
    args = ["record", str(out), "--robot", rig.robot_url, "--takktile", rig.takktile_url,
            "--duration", str(DURATION_S), "--trial", "lost"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, *prefix, *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)  # fmt: skip
    procs.append(proc)
    return proc


def wait_for(path: Path, proc: subprocess.Popen[str], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path.name} did not appear"
        time.sleep(0.02)


def printed_counters(stdout: str, stream: str) -> tuple[int, int]:
    """(gaps, reconnects) of `stream` in the timing report `slipkit record` prints."""
    found = re.search(rf"^\s*{stream}: .* gaps (\d+), reconnects (\d+)$", stdout, re.MULTILINE)
    assert found, f"no {stream} line in the timing report:\n{stdout}"
    return int(found[1]), int(found[2])


def events(path: Path, stream: str) -> list[str]:
    """The event kinds /diagnostics recorded for `stream` (lost, reconnected, gap, …)."""
    with TrialReader(path) as reader:
        return [
            dict((kv.key, kv.value) for kv in status.values).get("event", "")
            for _, array in reader.messages(topics.DIAGNOSTICS)
            for status in array.status
            if status.name == f"slipkit/recorder/{stream}"
        ]


def finished_trial(path: Path) -> tuple[TimingReport, dict[str, np.ndarray]]:
    """The trial's timing report and a few columns; asserts it is whole and consistent."""
    with TrialReader(path) as reader:
        assert reader.finished, path
        timing = reader.timing
        sync, raw = reader.frame(topics.SYNC_SAMPLE), reader.frame(topics.TAKKTILE_RAW)
        robot = reader.frame(topics.ROBOT_STATE)
    assert timing is not None
    assert sync["seq"].to_list() == list(range(len(sync)))
    assert sync["takktile_seq"].to_list() == raw["seq"].to_list()  # every frame synced once
    assert timing.samples == len(sync)
    return timing, {
        "sync_skew_ns": sync["robot_skew_ns"].to_numpy(),
        "raw_receive_ns": raw["receive_ns"].to_numpy(),
        "controller_time_s": robot["controller_time_s"].to_numpy(),
    }


@pytest.mark.slow
def test_rtde_drop_and_stall_mid_record(
    sim_rig: SimRig, tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    proc = record(procs, ["-m", "slipkit"], tmp_path, sim_rig)
    partial, scratch = tmp_path / f"lost.mcap{PARTIAL_SUFFIX}", tmp_path / "so-far.mcap"

    def robot_states(at_least: int) -> Callable[[], bool]:
        def enough() -> bool:
            assert proc.poll() is None, proc.communicate()
            return flushed(partial, scratch, topics.ROBOT_STATE) >= at_least

        return enough

    wait_until(robot_states(50), what="robot states in the recording", timeout=60, poll_s=0.1)
    sim_rig.faults.drop_rtde()  # every RTDE connection closed: the receiver must reconnect
    dropped_at = flushed(partial, scratch, topics.ROBOT_STATE)
    # reconnected: half a second of robot states written since the drop
    wait_until(robot_states(dropped_at + 50), what="robot states after the drop", timeout=60, poll_s=0.1)
    sim_rig.faults.stall(0.15)  # no packages for 150 ms (< the 250 ms stale timeout): a gap only
    spawned = rigs_of(proc.pid)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    assert f"recorded {tmp_path / 'lost.mcap'}" in out
    assert spawned == set(), "record without --sim started a simulated rig"
    assert sim_rig.alive, "the recorder took the rig it was pointed at down"

    timing, cols = finished_trial(tmp_path / "lost.mcap")
    gaps, reconnects = printed_counters(out, "robot")
    assert reconnects == timing.reconnects["robot"] == 1
    assert gaps == timing.gaps["robot"] >= 2  # the reconnection's and the stall's
    # The board is never lost. Its interval gaps are not counted here: ur-rtde's reconnect holds
    # the GIL for tens of ms (its constructor is native code), and a host that does not read in
    # time loses the board's frames for real (it holds one), so their number follows the
    # machine's load; the stream going on at 100 Hz is checked below.
    tk_gaps, tk_reconnects = printed_counters(out, "takktile")
    assert tk_reconnects == timing.reconnects["takktile"] == 0 and tk_gaps == timing.gaps["takktile"]
    kinds = events(tmp_path / "lost.mcap", "robot")
    assert {"lost", "reconnected", "gap"} <= set(kinds), kinds
    steps = np.diff(cols["controller_time_s"])
    assert (steps > 0).all() and steps.max() > 0.1  # packages missing, none repeated
    assert (cols["sync_skew_ns"] > 0).any()  # frames in a gap hold the last robot state, aged
    assert len(cols["raw_receive_ns"]) >= 0.9 * DURATION_S * 100  # the TakkTile went on at 100 Hz


@pytest.mark.slow
def test_takktile_unplug_mid_record(
    sim_rig: SimRig, tmp_path: Path, procs: list[subprocess.Popen[str]]
) -> None:
    proc = record(procs, ["-c", UNPLUGGING_CLI, "1.8", "0.4"], tmp_path, sim_rig)
    out, err = proc.communicate(timeout=40)
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err
    assert f"recorded {tmp_path / 'lost.mcap'}" in out

    timing, cols = finished_trial(tmp_path / "lost.mcap")
    gaps, reconnects = printed_counters(out, "takktile")
    assert reconnects == timing.reconnects["takktile"] == 1
    assert gaps == timing.gaps["takktile"] >= 1
    assert printed_counters(out, "robot")[1] == 0
    kinds = events(tmp_path / "lost.mcap", "takktile")
    assert {"lost", "reconnected"} <= set(kinds), kinds
    assert np.diff(cols["raw_receive_ns"]).max() > 300 * MS  # the 0.4 s without the board is in the data
