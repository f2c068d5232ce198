"""Issue 13 item 16: SIGKILL of `slipkit record --sim` loses at most 0.5 s of every stream.

Reproduced: killed at 8 points, a recording lost 0.126–0.505 s; one kill exceeded the 0.5 s that
docs/trial-format.md promises. Here six recordings of 6 s (three side by side: a loaded machine)
are killed, four at seeded random points and two just before a flush falls due, found by watching
the `.partial` grow (the worst case a kill point can hit: everything since the last flush is lost).

Loss, per stream = (this process's monotonic clock right after `kill()` returned) − (the monotonic
stamp of the stream's last message that `slipkit recover` kept: `/sync/sample` `stamp_ns`,
`/takktile/raw` and `/robot/state` `receive_ns`). CLOCK_MONOTONIC is system-wide, so the kill time
is the truth, not anything the trial says about itself. `SLIPKIT_FAULT_SEED` picks other points.
"""

from __future__ import annotations

import itertools
import os
import random
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from bench.durability import start_recording
from recorder.syncconfig import SyncConfig
from schemas import topics
from schemas.recover import recover
from schemas.trial import TrialReader
from tests.faults.procs import kill_rigs, rigs_of, wait_gone

SEED = int(os.environ.get("SLIPKIT_FAULT_SEED", "1316"))
PROMISE_NS = 500_000_000  # docs/trial-format.md: a killed recorder loses at most 0.5 s
RECORD_S = 6.0
RANDOM_KILLS = 4
BEFORE_FLUSH_KILLS = 2
SIDE_BY_SIDE = 3
START_TIMEOUT_S = 60.0
STAMPS = {topics.SYNC_SAMPLE: "stamp_ns", topics.TAKKTILE_RAW: "receive_ns", topics.ROBOT_STATE: "receive_ns"}
WATCH_S = 1.6  # long enough to see three flushes even at the old 0.5 s interval
ONE_FLUSH_NS = 20_000_000  # growths closer than this are the writes of one flush
EARLY_NS = 8_000_000  # how long before the flush falls due the kill is sent (sleeps overshoot)


@dataclass(frozen=True)
class Killed:
    """One recording after its SIGKILL and `slipkit recover`."""

    name: str
    how: str
    loss_ns: dict[str, int]  # per topic
    recovery: str

    def __str__(self) -> str:
        lost = ", ".join(f"{topic} {ns / 1e9:.3f} s" for topic, ns in self.loss_ns.items())
        return f"{self.name} ({self.how}): lost {lost}; {self.recovery}"


def next_growth(partial: Path, until_ns: int) -> int | None:
    """The monotonic time the `.partial` next grows (a flush), or None by `until_ns`."""
    size = partial.stat().st_size
    while time.monotonic_ns() < until_ns:
        if partial.stat().st_size != size:
            return time.monotonic_ns()
        time.sleep(0.0005)
    return None


def sleep_until(t_ns: int) -> None:
    """Sleep to a monotonic time: coarse, then in short naps (a long sleep overshoots under load)."""
    time.sleep(max(0.0, (t_ns - time.monotonic_ns()) / 1e9 - 0.02))
    while time.monotonic_ns() < t_ns:
        time.sleep(0.0002)


def wait_before_next_flush(partial: Path, proc: subprocess.Popen[bytes], log: Path) -> str:
    """Sleep until just before the `.partial`'s next flush is due: the shortest flush-to-flush
    interval seen, counted from a flush just seen."""
    flushes: list[int] = []
    end = time.monotonic_ns() + round(WATCH_S * 1e9)
    while (grew := next_growth(partial, end)) is not None:
        if not flushes or grew - flushes[-1] > ONE_FLUSH_NS:
            flushes.append(grew)
    assert len(flushes) >= 3, (
        f"{partial.name} grew {len(flushes)} times in {WATCH_S} s (exit {proc.poll()}): "
        f"{log.read_text()[-1500:]}"
    )
    interval = min(b - a for a, b in itertools.pairwise(flushes))
    grew = next_growth(partial, time.monotonic_ns() + 2 * interval)
    assert grew is not None, f"{partial.name} stopped growing"
    sleep_until(grew + interval - EARLY_NS)
    return f"{(time.monotonic_ns() - grew) / 1e6:.0f} ms after a flush, {interval / 1e6:.0f} ms apart"


def kill_and_recover(out: Path, name: str, offset_s: float | None) -> Killed:
    """Record, SIGKILL at `offset_s` into the recording (None: just before a flush), recover."""
    proc, partial, log = start_recording(out, name, RECORD_S)
    rigs: set[int] = set()
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not partial.exists():
            assert proc.poll() is None, f"{name} exited {proc.returncode}: {log.read_text()[-1500:]}"
            assert time.monotonic() < deadline, f"{name} did not start recording"
            time.sleep(0.005)
        opened_ns = time.monotonic_ns()
        rigs = rigs_of(proc.pid)
        if offset_s is None:
            how = wait_before_next_flush(partial, proc, log)
        else:
            how = f"{offset_s:.2f} s in"
            sleep_until(opened_ns + round(offset_s * 1e9))
        assert proc.poll() is None, (
            f"{name} exited {proc.returncode} before its kill point: {log.read_text()}"
        )
        proc.send_signal(signal.SIGKILL)
        killed_ns = time.monotonic_ns()  # after kill() returned: never before the recorder died
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
        kill_rigs(wait_gone(rigs))
    recovered = recover(partial)  # what `slipkit recover` runs, without another interpreter start-up
    with TrialReader(recovered.output) as reader:
        counts = reader.message_counts()
        loss: dict[str, int] = {}
        for topic, column in STAMPS.items():
            assert counts.get(topic), f"{name}: no {topic} recovered ({how})"
            loss[topic] = killed_ns - int(reader.frame(topic)[column].to_numpy().max())
        seq = reader.frame(topics.SYNC_SAMPLE)["seq"].to_list()
    assert seq == list(range(len(seq))), f"{name}: the recovered /sync/sample is not a prefix"
    return Killed(
        name, how, loss, "complete" if recovered.complete else f"torn tail of {recovered.dropped_bytes} B"
    )


@pytest.mark.slow
def test_sigkill_at_random_points_and_before_a_flush_loses_at_most_half_a_second(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    offsets: list[float | None] = [rng.uniform(0.5, RECORD_S - 1.0) for _ in range(RANDOM_KILLS)]
    offsets += [None] * BEFORE_FLUSH_KILLS
    jobs = [(f"kill-{i}", offset) for i, offset in enumerate(offsets)]
    with ThreadPoolExecutor(max_workers=SIDE_BY_SIDE) as pool:
        killed = list(pool.map(lambda job: kill_and_recover(tmp_path, *job), jobs))
    report = "\n".join(str(k) for k in killed)
    for k in killed:
        for topic, lost in k.loss_ns.items():
            assert 0 < lost <= PROMISE_NS, f"{k.name}: {topic} lost {lost / 1e9:.3f} s > 0.5 s\n{report}"
    print(report)  # shown with -s / -rP: the measured losses


def test_a_frame_cannot_wait_for_its_robot_sample_beyond_the_durability_budget() -> None:
    SyncConfig(max_wait_ns=100_000_000)
    with pytest.raises(ValueError, match=r"max_wait_ns must be <= 100000000 \(100 ms\)"):
        SyncConfig(max_wait_ns=100_000_001)
