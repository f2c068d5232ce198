"""SIGKILL `slipkit run --sim` at random points of a campaign, then `--resume` it to the end.

One campaign of three short trials, killed three times (mid trial 0, mid trial 1, just after trial 1
finished) and resumed after each kill. After every kill: each finished trial is valid and untouched
since it finished; the one `.partial` recovers into a valid trial that lost at most the flush
interval; the killed command's simulated rig exits by itself; the resume moves the `.partial`
aside unchanged and records what is missing. `SLIPKIT_FAULT_SEED` picks other kill times.
"""

from __future__ import annotations

import hashlib
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from schemas import topics
from schemas.recover import recover
from schemas.trial import PARTIAL_SUFFIX, TrialReader
from tests.faults.procs import RIG_SCAN_S, ROOT, kill_rigs, rigs_of, wait_gone

SEED = int(os.environ.get("SLIPKIT_FAULT_SEED", "20261214"))
TRIALS = [f"kill-00{i}-planar-static-hold-2.5N-r{i}" for i in range(3)]
PLAN = """
name = "kill"
surfaces = ["planar"]
forces = [2.5]               # N: a short settle
repeats = 3                  # three trials of ~2 s

[rig.force]
approach_speed_mps = 0.015

[[maneuvers]]
kind = "static"
hold_s = 0.6
"""
# docs/trial-format.md, Durability: a killed recorder loses at most the last flush interval
FLUSH_INTERVAL_NS = 500_000_000
# ... plus the frames still in flight when it died: a sync sample waits up to 40 ms for the robot
# sample after its frame, and is written when drained (the same margin as tests/slipkit).
IN_FLIGHT_NS = 150_000_000
START_TIMEOUT_S = 60.0


@dataclass
class Campaign:
    """The campaign's directory and what the test has seen of it."""

    plan: Path
    out: Path
    logs: Path
    finished: dict[str, str] = field(default_factory=dict)  # trial file -> sha256 when first seen
    partial_seen_ns: dict[str, int] = field(default_factory=dict)  # .partial -> when it appeared
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)
    rigs: set[int] = field(default_factory=set)


@pytest.fixture
def campaign(tmp_path: Path) -> Iterator[Campaign]:
    plan = tmp_path / "kill.toml"
    plan.write_text(PLAN)
    (tmp_path / "logs").mkdir()
    state = Campaign(plan=plan, out=tmp_path / "out", logs=tmp_path / "logs")
    try:
        yield state
    finally:
        for proc in state.procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
            state.rigs |= rigs_of(proc.pid)
        kill_rigs(wait_gone(state.rigs, timeout_s=5.0))


def stem(partial: Path) -> str:
    """The trial name of NAME.mcap.partial (names hold dots: 2.5N)."""
    return partial.name.removesuffix(f".mcap{PARTIAL_SUFFIX}")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def start(c: Campaign, *, resume: bool) -> subprocess.Popen[bytes]:
    n = len(c.procs)
    args = [sys.executable, "-m", "slipkit", "run", str(c.plan), "--sim", "--out", str(c.out)]
    with (c.logs / f"{n}.out").open("wb") as out, (c.logs / f"{n}.err").open("wb") as err:
        proc = subprocess.Popen([*args, *(["--resume"] if resume else [])], cwd=ROOT, stdout=out, stderr=err,
                                stdin=subprocess.DEVNULL)  # fmt: skip
    c.procs.append(proc)
    return proc


def log(c: Campaign, proc: subprocess.Popen[bytes]) -> str:
    n = c.procs.index(proc)
    return (c.logs / f"{n}.out").read_text() + (c.logs / f"{n}.err").read_text()


def watch(c: Campaign, proc: subprocess.Popen[bytes], until: Path) -> None:
    """Poll the output directory until `until` exists, noting when each `.partial` appears and
    recording every newly finished trial's hash (its bytes must never change after that)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    scanned = 0.0
    while True:
        now = time.monotonic_ns()
        if time.monotonic() - scanned >= RIG_SCAN_S:
            c.rigs |= rigs_of(proc.pid)
            scanned = time.monotonic()
        for path in c.out.glob("*.mcap*") if c.out.is_dir() else ():
            if path.name.endswith(PARTIAL_SUFFIX):
                c.partial_seen_ns.setdefault(path.name, now)
            elif path.name not in c.finished:
                c.finished[path.name] = sha256(path)
        if until.exists():
            return
        assert proc.poll() is None, f"`slipkit run` ended before {until.name} appeared:\n{log(c, proc)}"
        assert time.monotonic() < deadline, f"{until.name} did not appear:\n{log(c, proc)}"
        time.sleep(0.02)


def kill(c: Campaign, proc: subprocess.Popen[bytes]) -> int:
    """SIGKILL the command (not its rig: that must go by itself); the monotonic time of the kill."""
    c.rigs |= rigs_of(proc.pid)
    killed_ns = time.monotonic_ns()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    return killed_ns


def check_rigs_gone(c: Campaign, proc: subprocess.Popen[bytes]) -> None:
    mine = c.rigs | rigs_of(proc.pid)
    assert mine, "no simulated rig was seen for `slipkit run --sim`"
    left = wait_gone(mine, timeout_s=10.0)
    assert not left, f"simulated rig(s) {sorted(left)} outlived `slipkit run` (pid {proc.pid})"


def check_finished(c: Campaign) -> None:
    """Every finished trial is a valid trial whose bytes have not changed since it finished."""
    for path in sorted(c.out.glob("*.mcap")):
        assert sha256(path) == c.finished.get(path.name, sha256(path)), f"{path.name} changed after finishing"
        c.finished.setdefault(path.name, sha256(path))
        with TrialReader(path) as reader:
            assert reader.finished and reader.timing is not None, path.name
            sync = reader.frame(topics.SYNC_SAMPLE)
        assert len(sync) > 50 and sync["seq"].to_list() == list(range(len(sync))), path.name


def check_partial(c: Campaign, killed_ns: int, recovered_dir: Path) -> Path | None:
    """The interrupted trial (if the kill hit one) recovers into a valid trial that lost at most the
    flush interval; recovery leaves the `.partial` as it was. Returns the `.partial`."""
    partials = sorted(c.out.glob(f"*{PARTIAL_SUFFIX}"))
    assert len(partials) <= 1, partials
    if not partials:
        return None
    partial = partials[0]
    before = sha256(partial)
    recovered_dir.mkdir(parents=True, exist_ok=True)
    report = recover(partial, recovered_dir / partial.name.removesuffix(PARTIAL_SUFFIX))
    assert sha256(partial) == before, "recovery modified its input"
    with TrialReader(report.output) as reader:
        assert reader.trial.trial_id == stem(partial)
        sync = reader.frame(topics.SYNC_SAMPLE) if report.per_topic.get(topics.SYNC_SAMPLE) else None
        raw = reader.frame(topics.TAKKTILE_RAW) if report.per_topic.get(topics.TAKKTILE_RAW) else None
    if sync is None or len(sync) == 0:  # nothing flushed yet: the trial must have just begun
        started_ns = c.partial_seen_ns.get(partial.name, killed_ns)
        assert killed_ns - started_ns <= FLUSH_INTERVAL_NS + IN_FLIGHT_NS, (
            f"{partial.name}: no /sync/sample recovered from a trial recording for "
            f"{(killed_ns - started_ns) / 1e9:.2f} s"
        )
        return partial
    stamps = sync["stamp_ns"].to_list()
    assert sync["seq"].to_list() == list(range(len(sync))), "the recovered samples are not a prefix"
    lost_ns = killed_ns - stamps[-1]
    assert 0 < lost_ns <= FLUSH_INTERVAL_NS + IN_FLIGHT_NS, (
        f"{partial.name}: the last recovered sample is {lost_ns / 1e9:.3f} s older than the kill"
    )
    # Nothing is missing before the loss either: every frame recovered up to the last sample has
    # its sync sample (a starved emulator may send fewer frames than the rate; those are not lost).
    assert raw is not None
    frames = raw.filter(raw["seq"] <= sync["takktile_seq"].max())["seq"].to_list()
    assert sync["takktile_seq"].to_list() == frames, "a recovered frame has no recovered sync sample"
    return partial


def resume_sets_aside(c: Campaign, partial: Path | None, digest: str | None) -> None:
    """`--resume` moved the interrupted recording to OUT/aborted/, byte for byte."""
    if partial is None:
        return
    assert not partial.exists(), f"{partial.name} is still in the output directory after --resume"
    moved = [p for p in (c.out / "aborted").glob(f"{stem(partial)}*") if sha256(p) == digest]
    assert moved, f"{partial.name} was not kept unchanged in {c.out / 'aborted'}"


@pytest.mark.slow
def test_sigkill_anywhere_in_a_campaign_loses_at_most_a_flush_interval(
    campaign: Campaign, tmp_path: Path
) -> None:
    c = campaign
    rng = random.Random(SEED)
    # (the run's --resume, the file whose appearance starts the clock, seconds after it to kill)
    kills = [
        (False, f"{TRIALS[0]}.mcap{PARTIAL_SUFFIX}", rng.uniform(0.5, 1.4)),  # mid trial 0
        (True, f"{TRIALS[1]}.mcap{PARTIAL_SUFFIX}", rng.uniform(0.5, 1.4)),  # mid trial 1
        (True, f"{TRIALS[1]}.mcap", rng.uniform(0.0, 0.4)),  # between trials 1 and 2
    ]
    partial: Path | None = None
    digest: str | None = None
    for n, (resume, mark, delay_s) in enumerate(kills):
        proc = start(c, resume=resume)
        watch(c, proc, c.out / mark)
        resume_sets_aside(c, partial, digest)
        time.sleep(delay_s)
        killed_ns = kill(c, proc)
        where = f"kill {n} (seed {SEED}): {delay_s:.2f} s after {mark} appeared"
        check_rigs_gone(c, proc)
        check_finished(c)
        partial = check_partial(c, killed_ns, tmp_path / f"recovered-{n}")
        digest = sha256(partial) if partial is not None else None
        assert n != 0 or partial is not None, f"{where}: the first kill must interrupt trial 0"

    last = start(c, resume=True)
    assert last.wait(timeout=120) == 0, log(c, last)
    output = log(c, last)
    assert "done: 3 of 3 trials" in output, output
    assert output.count("skipped ") == 2, output  # trials 0 and 1 were recorded before the last kill
    resume_sets_aside(c, partial, digest)
    check_rigs_gone(c, last)
    check_finished(c)
    assert sorted(p.name for p in c.out.glob("*.mcap*")) == [f"{t}.mcap" for t in TRIALS]
