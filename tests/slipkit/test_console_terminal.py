"""`slipkit console` in a real terminal (tmux) against the simulated rig, driven by keys as an
operator would: jog down until contact shows, teach, run one asterisk, mark it bad, re-record it;
then the files are checked — the plan, rejected/, the review note, the export — and the trial's
timing against the same maneuver recorded without the screen. And closing the terminal mid-jog
stops the arm, measured through a receive connection of the test's own."""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import rtde_receive

from maneuvers.plan import load_plan
from schemas.trial import TrialReader
from slipkit.commands.run import SIM_START_POSE
from tests.cli import slipkit
from tests.tmux import Tmux

PLAN = """\
# The console test's plan: one surface, one short asterisk.
name = "bench"
surfaces = ["planar"]   # the simulated rig's flat plate
forces = [5.0]          # N

[rig.force]
approach_speed_mps = 0.01   # m/s: the approach after the move to the start pose

[[maneuvers]]
kind = "asterisk"       # the plan's own trial (the test runs one by hand instead)
speeds = [0.05]
directions = [0]
stroke_length_m = 0.005
"""
#: The run-one form's defaults (speed 0.05 m/s, primary directions, 5 N, one repeat) as a
#: command line, for the trial recorded without the screen.
RUN_ONE = ("--surface", "planar", "--kind", "asterisk", "--speed", "0.05", "--directions", "primary",
           "--force", "5")  # fmt: skip
SHORTENED_NAME = re.compile(r"([●◌] [a-z]+|last)\s+…")  # the mode line (any state) or the last trial
TRIAL_POLL_S = 0.5  # how often the screen is read while a trial records (tmux redraws it each time)
ROBOT = re.compile(r"ur://(127\.\d+\.\d+\.\d+)")


def hold(term: Tmux, key: str, *, until: Callable[[str], bool], timeout_s: float) -> str:
    """Hold `key` as a terminal's key repeat does (a key event every 40 ms) until the screen
    satisfies `until`; the screen then."""
    deadline = time.monotonic() + timeout_s
    sent = 0
    while True:
        term.send(key)
        sent += 1
        time.sleep(0.04)
        if sent % 5 == 0:
            screen = term.screen()
            if until(screen):
                return screen
        if time.monotonic() > deadline:
            raise AssertionError(f"holding {key} for {timeout_s} s did not get there:\n{term.screen()}")


def start_console(tmp_path: Path, *extra: str, size: tuple[int, int] = (80, 24)) -> tuple[Tmux, Path, Path]:
    plan, out = tmp_path / "plan.toml", tmp_path / "out"
    plan.write_text(PLAN)
    term = Tmux(tmp_path, width=size[0], height=size[1])
    term.start(["console", str(plan), "--sim", "--out", str(out), *extra], log=tmp_path / "exit.log")
    term.wait_for(lambda s: "◌ idle" in s and "ur://" in s, 60, "the rig open and idle")
    return term, plan, out


#: What the screen must show at every size: the live panel's fields, the campaign, the keys.
LABELS = ("phase", "stroke", "force", "TCP x", " y ", " z ", "mm/s", "ω", "rad/s", "Hz", "dropped",
          "gaps", "skew", "p0", "p1", "p2", "p3", "p4", "p5", "jog:", "plan bench", "surface planar",
          "trials 1:", "done", "bad", "left", "next trial", "last", "Esc STOP", "t teach", "o run one",
          "n next", "k keep", "b bad", "r re-record", "s surface", "q quit", "PgUp/PgDn")  # fmt: skip


def assert_everything_shown(screen: str, recording: bool) -> None:
    """Every field on screen, none cut short (a trial's name is shortened at its start on
    purpose, the log has it whole)."""
    missing = [label for label in LABELS if label not in screen]
    assert not missing, f"{missing} not on the screen:\n{screen}"
    cut = [line for line in screen.splitlines() if "…" in line and not SHORTENED_NAME.search(line)]
    assert not cut, f"cut short:\n{screen}"
    if recording:
        for label in ("target", "tk ", "rb ", "ft ", "sync "):
            assert label in screen, f"{label!r} not on the screen while recording:\n{screen}"


def timing(path: Path) -> dict[str, float]:
    with TrialReader(path) as reader:
        report = reader.timing
    assert report is not None
    return {
        "rate_hz": report.effective_rate_hz,
        "interval_p99_ms": report.interval_error_p99_ns / 1e6,
        "skew_p99_ms": report.skew_p99_ns / 1e6,
    }


@pytest.mark.slow
def test_an_operator_session_in_a_real_terminal(tmp_path: Path) -> None:
    term, plan, out = start_console(tmp_path, "--jog-speed", "15")
    try:
        # Jog down from the rig's home pose (50 mm above the plate) until contact is shown.
        screen = hold(term, "PageDown", until=lambda s: "CONTACT" in s, timeout_s=30)
        assert "force" in screen
        # Lift off a few millimetres and teach that pose as the planar surface's start pose.
        hold(term, "PageUp", until=lambda s: "CONTACT" not in s, timeout_s=10)
        for _ in range(6):
            term.send("PageUp")
            time.sleep(0.04)
        time.sleep(0.6)  # the dead-man stops the lift
        term.send("t")
        screen = term.wait_for(lambda s: "taught planar" in s, 10, "the taught pose")
        # One asterisk from the run-one form, with its defaults.
        term.send("o")
        term.wait_for(lambda s: "Run one maneuver" in s, 10, "the run-one form")
        term.send("Enter")
        term.wait_for(lambda s: "● recording" in s and "phase slide" in s, 60, "the recording")
        assert_everything_shown(term.screen(), recording=True)
        screen = term.wait_for(
            lambda s: "force RMS error" in s, 120, "the trial's summary", poll_s=TRIAL_POLL_S
        )
        assert_everything_shown(screen, recording=False)
        (first,) = out.glob("manual-*.mcap")
        # Marked bad with a note, then recorded again.
        term.send("b")
        term.wait_for(lambda s: "Mark the last trial bad" in s, 10, "the note form")
        term.type("the object shifted")
        term.send("Enter")
        term.wait_for(lambda s: "marked the last trial bad" in s, 20, "the bad mark")
        term.send("r")
        term.wait_for(lambda s: "● recording" in s, 60, "the second recording")
        term.wait_for(
            lambda s: "force RMS error" in s and "◌ idle" in s, 120, "the second summary", poll_s=TRIAL_POLL_S
        )
        term.send("q")
        log = tmp_path / "exit.log"
        deadline = time.monotonic() + 30
        while "EXITED" not in (log.read_text() if log.exists() else ""):
            assert time.monotonic() < deadline, f"the console did not quit:\n{term.screen()}"
            time.sleep(0.2)
        assert "EXITED 0" in log.read_text()
    finally:
        term.close()

    # The plan holds the taught pose, its comments intact.
    text = plan.read_text()
    for line in PLAN.splitlines():
        if not line.startswith("surfaces"):
            assert line in text.splitlines()
    assert "# the simulated rig's flat plate" in text
    taught = load_plan(plan).trials[0].surface.start_pose
    assert taught is not None
    assert 0.2005 < taught[2] < 0.23, taught  # just above the plate (top at 0.200 m), out of contact
    assert taught[:2] == pytest.approx(SIM_START_POSE[:2], abs=1e-3)

    # The bad trial is in rejected/ with its note; the one recorded again is in its place.
    rejected = out / "rejected" / first.name
    assert rejected.is_file() and first.is_file()
    with TrialReader(rejected) as reader:
        review = reader.review
    assert review is not None and review.verdict == "bad" and review.note == "the object shifted"
    with TrialReader(first) as reader:
        assert reader.review is None
        start_z = reader.frame("/robot/state").get_column("tcp_pose_2")[0]
    assert start_z == pytest.approx(taught[2], abs=0.002)  # it started at the taught pose

    # The export skips the bad trial (given it explicitly) and says so.
    dataset = tmp_path / "dataset"
    result = slipkit("export", str(first), str(rejected), "-o", str(dataset), timeout=300)
    assert result.code == 0, result
    assert "marked bad" in result.err + result.out
    card = json.loads((dataset / "card.json").read_text())
    (left_out,) = card["marked_bad"]
    assert left_out["note"] == "the object shifted" and left_out["file"].endswith(first.name)

    # The screen did not slow the recording: the same maneuver recorded without it, by
    # `slipkit run-one` in the same kind of terminal, read as often.
    plain = tmp_path / "plain"
    term = Tmux(tmp_path, width=80, height=24)
    try:
        term.start(["run-one", str(plan), *RUN_ONE, "--sim", "--out", str(plain)], log=tmp_path / "plain.log")
        term.wait_for(lambda s: "done: 1 of 1" in s, 120, "the run-one trial", poll_s=TRIAL_POLL_S)
    finally:
        term.close()
    (without,) = plain.glob("*.mcap")
    console, cli = timing(first), timing(without)
    # One-sided: the screen must cost the recording nothing; a baseline that the loaded machine
    # spoiled (seen: 99.75 Hz with a 2.2 ms p99 beside another test run) is no fault of the console.
    assert abs(console["rate_hz"] - 100.0) <= abs(cli["rate_hz"] - 100.0) + 0.05, (console, cli)
    # The interval error's p99 over one 10-s trial is noisy on 2 shared cores (0.2-1.5 ms for the
    # same command); a screen that held the interpreter (12 ms redraws) gave 99.94 Hz and 1.7 ms.
    assert console["interval_p99_ms"] <= max(2.0, cli["interval_p99_ms"] + 1.5), (console, cli)
    assert console["skew_p99_ms"] <= max(1.0, cli["skew_p99_ms"] + 1.0), (console, cli)


class SpeedLog:
    """The arm's TCP speed read by a receive connection of the test's own (ground truth)."""

    def __init__(self, host: str) -> None:
        self.receive = rtde_receive.RTDEReceiveInterface(host, 125.0, ["actual_TCP_speed"])
        self.samples: list[tuple[float, float]] = []  # (monotonic s, speed m/s)
        self.lost_at: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            if not self.receive.isConnected():
                self.lost_at = time.monotonic()
                return
            v = self.receive.getActualTCPSpeed()
            self.samples.append((time.monotonic(), float(sum(c * c for c in v[:3]) ** 0.5)))
            time.sleep(0.004)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.receive.disconnect()


@pytest.mark.slow
def test_closing_the_terminal_mid_jog_stops_the_arm(tmp_path: Path) -> None:
    term, _, _ = start_console(tmp_path, size=(160, 48))
    try:
        assert_everything_shown(term.screen(), recording=False)
        match = ROBOT.search(term.screen())
        assert match is not None
        speeds = SpeedLog(match.group(1))
        try:
            hold(term, "PageUp", until=lambda s: "◌ jogging" in s, timeout_s=10)
            for _ in range(10):  # moving at the jog speed (lifting: nothing in the way)
                term.send("PageUp")
                time.sleep(0.04)
            moving = [v for t, v in speeds.samples[-10:]]
            assert max(moving) > 0.004, moving  # 5 mm/s
            closed = time.monotonic()
            term.kill_window()  # SIGHUP to the console, mid-jog
            time.sleep(1.0)
        finally:
            speeds.close()
    finally:
        term.close()
    after = [(t - closed, v) for t, v in speeds.samples if t > closed]
    assert after, "no reading after the terminal closed"
    # At rest well inside the jog's dead-man (0.25 s): the hang-up itself stopped it.
    at_rest = next((t for t, v in after if v < 1e-4), None)
    assert at_rest is not None and at_rest < 0.2, after[:40]
    assert all(v < 1e-4 for t, v in after if t > at_rest + 0.05), "the arm moved again"
