"""`slipkit record` as a user runs it: --sim trials, Ctrl-C, SIGKILL + recover, clean errors."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from schemas import topics
from schemas.recover import recover
from schemas.trial import TrialReader
from sim.launcher import SimRig
from tests.cli import assert_clean_error, slipkit, slipkit_popen
from tests.partial import flushed
from tests.wait import wait_until

FLUSH_INTERVAL_NS = 500_000_000
#: Sync samples a background recording has written before a test signals it (half a second at
#: 100 Hz): the trial a signal finishes then has data to check.
READY_SAMPLES = 50


def rig_children(pid: int) -> list[int]:
    """Pids of simulated-rig processes whose parent is `pid`."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"sim.rig" in cmdline:
            found.append(int(entry.name))
    return found


def gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")


@pytest.fixture
def recorder(tmp_path: Path) -> Iterator[list[subprocess.Popen[str]]]:
    """Background `slipkit record` processes, killed (with their rigs) if a test leaves them."""
    procs: list[subprocess.Popen[str]] = []
    yield procs
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=10)


def start_recording(
    procs: list[subprocess.Popen[str]], out: Path, name: str, *, samples: int = READY_SAMPLES
) -> subprocess.Popen[str]:
    """`slipkit record --sim` in the background, returned once it has flushed `samples` sync samples
    (past start-up: recording, a signal finishes the trial rather than aborting the start)."""
    proc = slipkit_popen("record", str(out), "--sim", "--trial", name)
    procs.append(proc)
    partial = out / f"{name}.mcap.partial"
    scratch = out.parent / f"{name}-so-far.mcap"

    def recording() -> bool:
        assert proc.poll() is None, proc.communicate()
        return flushed(partial, scratch) >= samples

    wait_until(recording, what=f"{samples} sync samples in {partial}", timeout=120, poll_s=0.1)
    return proc


@pytest.mark.slow
def test_sim_trial_with_metadata(tmp_path: Path) -> None:
    result = slipkit(
        "record",
        str(tmp_path),
        "--sim",
        "--duration",
        "1.5",
        "--trial",
        "t1",
        "--surface",
        "cylinder-y",
        "--operator",
        "ada",
        "--notes",
        "first",
        "--sync",
        "last",
    )
    assert result.code == 0, result.err
    assert f"recorded {tmp_path / 't1.mcap'}" in result.out
    assert "sync samples" in result.out and "interval error" in result.out  # the timing report
    with TrialReader(tmp_path / "t1.mcap") as reader:
        trial, timing, counts = reader.trial, reader.timing, reader.message_counts()
        sync = reader.frame(topics.SYNC_SAMPLE)
        contact = reader.contact
    # issue 14: no maneuver, no force zeroing: the record and the terminal say how contact is decided
    assert contact is not None and contact.rule == "barometers" and not contact.force_zeroed
    assert "contact: no force zeroing (slipkit record drives no maneuver): contact is decided" in result.out
    assert (trial.surface, trial.surface_axis, trial.operator, trial.source) == (
        "cylinder",
        "y",
        "ada",
        "simulated",
    )
    assert timing is not None and timing.samples == counts[topics.SYNC_SAMPLE] >= 130
    assert counts[topics.SYNC_SAMPLE] == counts[topics.TAKKTILE_RAW]
    assert (sync["sync_mode"] == 1).all()
    again = slipkit("record", str(tmp_path), "--sim", "--duration", "1", "--trial", "t1")
    assert_clean_error(again, "already exists")


@pytest.mark.slow
def test_ctrl_c_finishes_and_twice_aborts(tmp_path: Path, recorder: list[subprocess.Popen[str]]) -> None:
    once = start_recording(recorder, tmp_path, "once")
    once.send_signal(signal.SIGINT)
    out, err = once.communicate(timeout=30)
    assert once.returncode == 0, err
    assert (tmp_path / "once.mcap").exists() and not (tmp_path / "once.mcap.partial").exists()
    with TrialReader(tmp_path / "once.mcap") as reader:
        assert reader.timing is not None and reader.timing.samples > 50

    twice = start_recording(recorder, tmp_path, "twice")
    twice.send_signal(signal.SIGINT)
    twice.send_signal(signal.SIGINT)
    out, err = twice.communicate(timeout=30)
    partial = tmp_path / "twice.mcap.partial"
    if twice.returncode == 0:  # the second Ctrl-C came after finishing had begun: complete anyway
        assert (tmp_path / "twice.mcap").exists()
        return
    assert twice.returncode == 130, err
    assert "slipkit recover" in out and partial.exists()
    report = recover(partial)
    assert report.messages > 0


@pytest.mark.slow
def test_sigkill_loses_at_most_the_flush_interval_and_the_rig_dies(
    tmp_path: Path, recorder: list[subprocess.Popen[str]]
) -> None:
    proc = start_recording(recorder, tmp_path, "killed")
    rigs = rig_children(proc.pid)
    assert len(rigs) == 1
    killed_ns = time.monotonic_ns()
    proc.kill()
    proc.wait(timeout=10)
    wait_until(lambda: gone(rigs[0]), what="the simulated rig to die with its recorder", timeout=10)
    report = recover(tmp_path / "killed.mcap.partial")
    assert report.messages > 0
    with TrialReader(report.output) as reader:
        sync = reader.frame(topics.SYNC_SAMPLE)
        raw = reader.frame(topics.TAKKTILE_RAW)
    assert sync["seq"].to_list() == list(range(len(sync)))
    assert raw["seq"].to_list() == list(range(len(raw)))
    lost_raw_ns = killed_ns - int(raw["receive_ns"].to_numpy().max())
    lost_sync_ns = killed_ns - int(sync["stamp_ns"].to_numpy().max())
    assert 0 < lost_raw_ns < FLUSH_INTERVAL_NS + 100_000_000  # frames are written as drained
    # sync samples also wait up to 40 ms for the robot sample after their frame
    assert 0 < lost_sync_ns < FLUSH_INTERVAL_NS + 150_000_000


def test_unreachable_robot_is_one_clear_line(tmp_path: Path) -> None:
    result = slipkit(
        "record",
        str(tmp_path),
        "--robot",
        "ur://127.0.0.254",
        "--takktile",
        "takktile://sim",
        "--duration",
        "1",
    )
    assert_clean_error(result, "cannot connect to the UR controller at 127.0.0.254")
    assert list(tmp_path.iterdir()) == []


def test_no_board_is_one_clear_line(tmp_path: Path, sim_rig: SimRig) -> None:
    result = slipkit("record", str(tmp_path), "--robot", sim_rig.robot_url, "--takktile", "takktile://usb")
    assert_clean_error(result, "TakkTile board")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--takktile", "takktile://sim"], "no robot"),
        (["--sim", "--robot", "ur://127.0.0.1"], "--sim starts its own rig"),
        (["--robot", "ur://h:30004"], "ur://HOST"),
        (["--robot", "ur://h", "--takktile", "takktile://bluetooth"], "TakkTile URL"),
        (["--sim", "--surface", "wood"], "--surface must be one of"),
        (["--sim", "--unit", "9"], "unit must be a board row"),
    ],
)
def test_bad_arguments_are_one_clear_line(tmp_path: Path, args: list[str], message: str) -> None:
    assert_clean_error(slipkit("record", str(tmp_path), *args), message)


def test_nothing_simulated_without_sim(tmp_path: Path) -> None:
    proc = slipkit_popen("record", str(tmp_path), "--robot", "ur://127.0.0.254")
    spawned = []
    while proc.poll() is None:
        spawned += rig_children(proc.pid)
        time.sleep(0.01)
    _, err = proc.communicate()
    assert proc.returncode != 0 and "127.0.0.254" in err  # it went to the robot it was given
    assert spawned == []  # and started no simulated rig
