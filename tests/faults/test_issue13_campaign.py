"""Issue 13, items 2, 5 and part of 14: stop signals, campaign bookkeeping, start-up and full disks.

Each test replays the issue's command on the simulated rig, as a user runs it (a subprocess):

* item 2: SIGTERM / SIGHUP to `slipkit run` mid-trial stop it like Ctrl-C: the trial finished and
  set aside in OUT/aborted/ (its outcome "interrupted"), one line, exit 143 / 129, the rig gone;
  `slipkit record` finishes its trial on SIGHUP, `slipkit sim` stops cleanly on SIGTERM;
* item 5: two Ctrl-C 0.3 s apart leave nothing in OUT/ and --resume records the trial again; a
  stray OUT/NAME.mcap without a completed maneuver is refused without --resume and re-recorded
  (with a warning, the stray kept in aborted/) with it;
* item 14: a write failure during `record` (the file-size limit, exactly where a full disk
  refuses writes) is one `error:` line and a recoverable `.partial`; Ctrl-C while the commands
  import, the simulated rig starts or the devices connect is one `error: interrupted` line,
  exit 130, no rig left and nothing in OUT/.
"""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from maneuvers.campaign import _set_aside, check_outputs
from maneuvers.plan import load_plan
from schemas import topics
from schemas.recover import recover
from schemas.trial import PARTIAL_SUFFIX, TrialReader
from sim.launcher import find_free_host
from tests.faults.conftest import write_plain_trial
from tests.faults.procs import RIG_SCAN_S, ROOT, Result, error_problem, kill_rigs, rigs_of, wait_gone
from tests.partial import flushed

pytestmark = pytest.mark.slow

TRIAL = "sig-000-planar-static-hold-2.5N-r0"
PLAN = """
name = "sig"
surfaces = ["planar"]
forces = [2.5]               # N: a short settle
repeats = 1                  # one trial of ~2 s

[rig.force]
approach_speed_mps = 0.01   # slow: no overshoot on a loaded machine

[[maneuvers]]
kind = "static"
hold_s = 0.6
"""
START_TIMEOUT_S = 90.0  # a loaded machine takes several seconds to import and start the rig
END_TIMEOUT_S = 60.0
#: The file-size limit of the `record` that meets a "full disk": the header, metadata and about a
#: second of data fit (the rlimit makes writes past it fail with EFBIG, where ENOSPC would).
FILE_LIMIT_BYTES = 96 * 1024
#: `python -m slipkit ARGS` under a file-size limit (the first argument).
LIMITED_CLI = (
    "import resource, runpy, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
    "limit = int(sys.argv[1]); resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)); "
    "sys.argv = ['slipkit', *sys.argv[2:]]; runpy.run_module('slipkit', run_name='__main__')"
)


@dataclass
class Cli:
    """One `slipkit` process started in the background, its output in files."""

    args: tuple[str, ...]
    proc: subprocess.Popen[bytes]
    logs: Path
    rigs: set[int] = field(default_factory=set)
    started: float = field(default_factory=time.monotonic)

    @property
    def err(self) -> str:
        return (self.logs / "err").read_text(errors="replace")

    @property
    def out(self) -> str:
        return (self.logs / "out").read_text(errors="replace")

    def result(self) -> Result:
        code = self.proc.returncode if self.proc.returncode is not None else -1
        return Result(self.args, code, self.out, self.err, time.monotonic() - self.started)

    def wait_until(self, ready: Callable[[], bool], what: str, timeout_s: float = START_TIMEOUT_S) -> None:
        """Poll until `ready()`, noting the rigs this process started."""
        deadline = time.monotonic() + timeout_s
        scanned = 0.0
        while not ready():
            if time.monotonic() - scanned >= RIG_SCAN_S:
                self.rigs |= rigs_of(self.proc.pid)
                scanned = time.monotonic()
            assert self.proc.poll() is None, f"`slipkit` ended before {what}:\n{self.result()}"
            assert time.monotonic() < deadline, f"no {what} within {timeout_s:g} s:\n{self.result()}"
            time.sleep(0.02)
        self.rigs |= rigs_of(self.proc.pid)

    def signal(self, *signums: int, gap_s: float = 0.3) -> None:
        for n, signum in enumerate(signums):
            if n:
                time.sleep(gap_s)
            self.rigs |= rigs_of(self.proc.pid)
            os.kill(self.proc.pid, signum)

    def finish(self) -> Result:
        """Wait for the exit; the simulated rig must be gone with it."""
        try:
            self.proc.wait(timeout=END_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
            raise AssertionError(f"`slipkit` did not exit after the signal:\n{self.result()}") from None
        left = wait_gone(self.rigs | rigs_of(self.proc.pid), timeout_s=10.0)
        assert not left, f"simulated rig(s) {sorted(left)} outlived `slipkit`:\n{self.result()}"
        left = wait_gone(arm_links_of(self.proc.pid), timeout_s=10.0)
        assert not left, f"arm process(es) {sorted(left)} outlived `slipkit`:\n{self.result()}"
        return self.result()


@pytest.fixture
def cli(tmp_path: Path) -> Iterator[Callable[..., Cli]]:
    """Start `python -m slipkit ARGS` (optionally under a file-size limit); all killed at the end."""
    started: list[Cli] = []
    lock = threading.Lock()

    def start(*args: str, file_limit: int | None = None) -> Cli:
        with lock:
            logs = tmp_path / f"logs-{len(started)}"
            logs.mkdir()
            started.append(Cli(tuple(args), _spawn(args, logs, file_limit), logs))
            return started[-1]

    yield start
    rigs: set[int] = set()
    for c in started:
        if c.proc.poll() is None:
            c.proc.kill()
            c.proc.wait(timeout=10)
        rigs |= c.rigs | rigs_of(c.proc.pid)
    kill_rigs(wait_gone(rigs, timeout_s=5.0))


def _spawn(args: tuple[str, ...], logs: Path, file_limit: int | None) -> subprocess.Popen[bytes]:
    command = [sys.executable, "-m", "slipkit", *args]
    if file_limit is not None:
        command = [sys.executable, "-c", LIMITED_CLI, str(file_limit), *args]
    with (logs / "out").open("wb") as out, (logs / "err").open("wb") as err:
        return subprocess.Popen(command, cwd=ROOT, stdout=out, stderr=err, stdin=subprocess.DEVNULL)


def plan_file(tmp_path: Path) -> Path:
    path = tmp_path / "sig.toml"
    path.write_text(PLAN)
    return path


def side_by_side(*jobs: Callable[[], None]) -> None:
    """Run independent scenarios at once (each mostly waits on its processes)."""
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        for future in [pool.submit(job) for job in jobs]:
            future.result()


def arm_links_of(parent_pid: int) -> set[int]:
    """Arm processes (`python -m maneuvers.arm_link --parent PID`) started by `parent_pid`."""
    found: set[int] = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        if "maneuvers.arm_link" in cmd and "--parent" in cmd and str(parent_pid) in cmd:
            found.add(int(entry.name))
    return found


def caught(pid: int) -> set[int]:
    """The signals process `pid` has a handler for (SigCgt in /proc/PID/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return set()
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:")), 16)
    return {n for n in range(1, 65) if mask >> (n - 1) & 1}


def maneuver_outcome(path: Path) -> str | None:
    """The outcome the trial's /diagnostics `maneuver` entry names (None: no such entry)."""
    with TrialReader(path) as reader:
        if topics.DIAGNOSTICS not in reader.channels:
            return None
        found = [s for _, array in reader.messages(topics.DIAGNOSTICS) for s in array.status]
    outcomes = [kv.value for s in found if s.name == "maneuver" for kv in s.values if kv.key == "outcome"]
    return outcomes[-1] if outcomes else None


def trial_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob("*.mcap*")) if folder.is_dir() else []


def assert_one_line(result: Result, starts: str) -> str:
    """A clean exit for a stop signal: no traceback, one `error:` line, last on stderr."""
    problem = error_problem(result, usage_ok=False)
    assert problem is None, f"{problem}:\n{result}"
    (line,) = [x for x in result.err.splitlines() if x.startswith("error: ")]
    assert line.startswith(f"error: {starts}"), result
    return line


#: What the executor logs when a maneuver ends by itself (force limit, lost link): on a heavily
#: loaded machine the simulated rig sometimes does, before the test's signal; that run is retried.
ENDED_EARLY = "maneuver ended early"
ATTEMPTS = 3


def tmp_so_far(out: Path) -> Path:
    """Where to recover what a trial writing into `out` has flushed so far (outside `out`)."""
    return out.with_name(f"{out.name}-so-far.mcap")


def interrupt_a_trial(cli: Callable[..., Cli], plan: Path, out: Path, *signums: int) -> Result:
    """`slipkit run PLAN --sim --out OUT`, `signums` sent (0.3 s apart) mid-trial; retried in a fresh
    OUT when the trial ended by itself before the signal."""
    for attempt in range(ATTEMPTS):
        if out.exists():
            out.rename(out.with_name(f"{out.name}-faltered-{attempt}"))
        c = cli("run", str(plan), "--sim", "--out", str(out))
        # mid-trial (approaching or holding), with some of it flushed to check afterwards
        so_far = functools.partial(flushed, out / f"{TRIAL}.mcap{PARTIAL_SUFFIX}", tmp_so_far(out))
        try:
            c.wait_until(lambda: so_far() > 20, "trial recording")  # noqa: B023  # called in this iteration
        except AssertionError:
            if c.proc.poll() is None or ENDED_EARLY not in c.err:
                raise
            result = c.finish()  # the rig ended the trial before its recording began: again
            continue
        faltered = ENDED_EARLY in c.err
        c.signal(*signums, gap_s=0.3)
        result = c.finish()
        if not (faltered or ENDED_EARLY in result.err):
            return result
    raise AssertionError(f"the simulated rig ended the trial by itself {ATTEMPTS} times:\n{result}")


def record_again(cli: Callable[..., Cli], plan: Path, out: Path) -> list[Result]:
    """`slipkit run PLAN --sim --out OUT --resume` until the trial is recorded (a user reruns it
    when the rig ended it by itself, as a loaded machine sometimes makes it)."""
    results: list[Result] = []
    for _ in range(ATTEMPTS):
        results.append(cli("run", str(plan), "--sim", "--out", str(out), "--resume").finish())
        if results[-1].code == 0 or ENDED_EARLY not in results[-1].err:
            return results
    return results


def interrupted_trial(out: Path) -> Path:
    """The interrupted trial: set aside in OUT/aborted/, nothing of it left in OUT/."""
    assert trial_files(out) == [], f"an interrupted trial is left in {out}: {trial_files(out)}"
    kept = trial_files(out / "aborted")
    assert len(kept) == 1 and kept[0].startswith(TRIAL), kept
    return out / "aborted" / kept[0]


# -- item 2: SIGTERM and SIGHUP act as Ctrl-C --------------------------------------------------


def test_sigterm_and_sighup_stop_a_campaign_like_ctrl_c(tmp_path: Path, cli: Callable[..., Cli]) -> None:
    plan = plan_file(tmp_path)

    def scenario(signum: int) -> None:
        out = tmp_path / f"out-{signal.Signals(signum).name}"
        result = interrupt_a_trial(cli, plan, out, signum)
        name = signal.Signals(signum).name
        assert result.code == 128 + signum, result
        line = assert_one_line(result, f"interrupted ({name}): trial {TRIAL} was stopped")
        assert f"{out / 'aborted'}" in line and "--resume" in line, line
        kept = interrupted_trial(out)
        with TrialReader(kept) as reader:  # finished: the trial up to the signal, indexed
            assert reader.finished and reader.timing is not None
            assert reader.message_counts()[topics.SYNC_SAMPLE] > 20
        assert maneuver_outcome(kept) == "interrupted"
        assert [t.name for t in check_outputs(load_plan(plan), out, resume=True)] == [TRIAL]

    side_by_side(lambda: scenario(signal.SIGTERM), lambda: scenario(signal.SIGHUP))


def test_sighup_finishes_a_recording_and_sigterm_stops_the_rig(
    tmp_path: Path, cli: Callable[..., Cli]
) -> None:
    def record() -> None:
        out = tmp_path / "rec"
        out.mkdir()
        c = cli("record", str(out), "--sim", "--trial", "hup")
        partial = out / f"hup.mcap{PARTIAL_SUFFIX}"
        c.wait_until(lambda: flushed(partial, tmp_path / "hup-so-far.mcap") > 50, "the recording")
        c.signal(signal.SIGHUP)
        result = c.finish()
        assert result.code == 0 and f"recorded {out / 'hup.mcap'}" in result.out, result
        assert trial_files(out) == ["hup.mcap"]
        with TrialReader(out / "hup.mcap") as reader:
            assert reader.finished and reader.timing is not None and reader.timing.samples > 50

    def sim() -> None:
        c = cli("sim", "--host", find_free_host(first=200))
        c.wait_until(lambda: "press Ctrl-C to stop" in c.err, "a running rig")
        c.signal(signal.SIGTERM)
        result = c.finish()
        assert result.code == 0 and "stopping (SIGTERM)" in result.err, result
        assert "Traceback" not in result.err, result

    side_by_side(record, sim)


# -- item 5: every trial that did not complete goes to aborted/, and --resume records it ---------


def test_two_ctrl_c_set_the_trial_aside_and_resume_records_it_again(
    tmp_path: Path, cli: Callable[..., Cli]
) -> None:
    plan = plan_file(tmp_path)
    out = tmp_path / "out"
    result = interrupt_a_trial(cli, plan, out, signal.SIGINT, signal.SIGINT)
    kept = interrupted_trial(out)
    assert result.code == 130, result
    assert_one_line(result, f"interrupted (SIGINT): trial {TRIAL} was stopped")
    if kept.name.endswith(PARTIAL_SUFFIX):  # the second Ctrl-C came before the file was finished
        assert recover(kept, tmp_path / "recovered.mcap").messages > 0
    else:
        assert maneuver_outcome(kept) == "interrupted"
    assert [t.name for t in check_outputs(load_plan(plan), out, resume=True)] == [TRIAL]

    # A stray OUT/NAME.mcap that records no maneuver outcome (what today's main leaves after two
    # Ctrl-C): refused without --resume, set aside and recorded again with it.
    stray = write_plain_trial(out / f"{TRIAL}.mcap")
    stray_bytes = stray.read_bytes()
    refused = cli("run", str(plan), "--sim", "--out", str(out))
    assert_one_line(refused.finish(), f"{stray} records no completed maneuver")
    runs = record_again(cli, plan, out)
    assert f"{stray} records no completed maneuver" in runs[0].err, runs[0]  # the warning
    result = runs[-1]
    assert result.code == 0, result
    assert "done: 1 of 1 trials" in result.err and "skipped" not in result.err, result
    assert maneuver_outcome(out / f"{TRIAL}.mcap") == "completed"
    assert [p.read_bytes() == stray_bytes for p in (out / "aborted").glob(f"{TRIAL}*")].count(True) == 1


# -- item 14: a full disk during `record`; Ctrl-C during start-up ----------------------------------


def test_a_write_failure_during_record_is_one_error_line_and_a_recoverable_partial(
    tmp_path: Path, cli: Callable[..., Cli]
) -> None:
    out = tmp_path / "full"
    out.mkdir()
    c = cli("record", str(out), "--sim", "--trial", "full", "--duration", "30", file_limit=FILE_LIMIT_BYTES)
    result = c.finish()
    assert result.code == 1, result
    assert result.out == "", result
    lines = [line for line in result.err.splitlines() if line.strip()]
    partial = out / f"full.mcap{PARTIAL_SUFFIX}"
    assert len(lines) == 1, f"want exactly one line on stderr:\n{result}"
    assert lines[0].startswith(f"error: writing {partial} failed"), result
    assert f"recoverable with `slipkit recover {partial}`" in lines[0], result
    assert trial_files(out) == [partial.name]
    report = recover(partial, tmp_path / "recovered.mcap")
    assert report.messages > 100
    with TrialReader(report.output) as reader:
        seqs = reader.frame(topics.SYNC_SAMPLE)["seq"].to_list()
    assert len(seqs) > 20 and seqs == list(range(len(seqs)))


def test_ctrl_c_during_start_up_is_one_line_and_leaves_nothing(
    tmp_path: Path, cli: Callable[..., Cli]
) -> None:
    plan = plan_file(tmp_path)

    def interrupt(command: str, when: str, delay_s: float = 0.0) -> None:
        out = tmp_path / f"{command}-{when}-{delay_s}"
        if command == "record":
            out.mkdir()
            c = cli("record", str(out), "--sim", "--duration", "5")
        else:
            c = cli("run", str(plan), "--sim", "--out", str(out))
        if when == "importing":  # the CLI's handlers are in place; the commands still import
            deadline = time.monotonic() + 10.0
            while signal.SIGHUP not in caught(c.proc.pid) and time.monotonic() < deadline:
                time.sleep(0.005)
        elif when == "rig":  # the simulated rig's process exists: starting, or devices connecting
            c.wait_until(lambda: bool(rigs_of(c.proc.pid)), "a simulated rig")
        time.sleep(delay_s)
        c.signal(signal.SIGINT)
        result = c.finish()
        where = f"`slipkit {command}`, Ctrl-C {delay_s} s after {when}"
        if command == "record" and result.code == 0:  # it was recording already: a whole trial
            assert len(trial_files(out)) == 1 and trial_files(out)[0].endswith(".mcap"), where
            return
        assert result.code == 130, f"{where}\n{result}"
        assert_one_line(result, "interrupted (SIGINT)")
        assert trial_files(out) == [], f"{where}: {trial_files(out)} left in {out}"

    side_by_side(
        lambda: interrupt("record", "importing"),
        lambda: interrupt("record", "rig"),
        lambda: interrupt("record", "rig", 1.0),
        lambda: interrupt("run", "rig", 0.5),
    )


def test_moved_aside_names_keep_the_trial_name(tmp_path: Path) -> None:
    """Names hold dots (2.5N): a second interrupted copy is NAME-2.mcap, not cut at the first dot."""
    for n in range(2):
        (tmp_path / f"{TRIAL}.mcap").write_bytes(b"x" * (n + 1))
        _set_aside(tmp_path / f"{TRIAL}.mcap")
    assert sorted(p.name for p in (tmp_path / "aborted").iterdir()) == [f"{TRIAL}-2.mcap", f"{TRIAL}.mcap"]


def test_a_signal_inside_a_write_waits_for_the_write_to_end() -> None:
    """The runner's gate: an interrupt raised by the CLI's handler never lands mid-write."""
    from maneuvers.interrupts import InterruptGate  # new with issue 13

    gate = InterruptGate()
    steps: list[str] = []

    def writes() -> None:
        with gate.hold():
            with gate.hold():  # nested: only the outermost end raises
                gate.interrupt(KeyboardInterrupt("first"))
                gate.interrupt(KeyboardInterrupt("second"))  # one is enough
                steps.append("inner write done")
            steps.append("outer write done")

    with pytest.raises(KeyboardInterrupt, match="first"):
        writes()
    assert steps == ["inner write done", "outer write done"] and gate.pending is None
    with gate.hold(release=False):
        gate.interrupt(KeyboardInterrupt("later"))
    with pytest.raises(KeyboardInterrupt, match="later"):
        gate.release()
    with pytest.raises(KeyboardInterrupt, match="now"):
        gate.interrupt(KeyboardInterrupt("now"))  # outside every hold: at once
