"""TimingCollector → TimingReport: rates, interval error, skew, overruns, streams."""

from __future__ import annotations

import pytest

from recorder.handlers import StreamStats
from recorder.timing import TimingCollector, format_report

MS = 1_000_000


def stats(name: str, received: int, **counts: int) -> StreamStats:
    base = {"dropped": 0, "missed": 0, "gaps": 0, "losses": 0, "reconnects": 0}
    base.update(counts)
    return StreamStats(name=name, received=received, connected=True, last_receive_ns=None, **base)


def test_report_figures() -> None:
    c = TimingCollector(10 * MS)
    for k in range(101):
        c.tick(
            deadline_ns=k * 10 * MS,
            wake_ns=k * 10 * MS + 50_000,
            end_ns=k * 10 * MS + 300_000,
            stages={"sync": 100_000},
            late_ns=2 * MS,
        )
    c.tick(
        deadline_ns=1010 * MS, wake_ns=1015 * MS, end_ns=1025 * MS, stages={"sync": 100_000}, late_ns=2 * MS
    )
    c.skipped(1)
    stamps = [k * 10 * MS for k in range(100)]
    stamps[50] += 2 * MS  # one frame 2 ms late: two intervals off by 2 ms
    for t in stamps[:-4]:
        c.sample(t, skew_ns=0)
    for t in stamps[-4:]:
        c.sample(t, skew_ns=-7 * MS)  # held samples: |skew| counts
    c.sample(1000 * MS, skew_ns=0)
    report = c.report([stats("takktile", 101), stats("robot", 126, missed=3, gaps=1, reconnects=1, losses=1)])
    assert report.samples == 101
    assert report.effective_rate_hz == pytest.approx(100.0)
    assert report.overruns == 2 and c.late_ticks == 1
    assert report.interval_error_p50_ns == 0 and report.interval_error_p99_ns == pytest.approx(
        2 * MS, rel=0.01
    )
    assert report.skew_p50_ns == 0 and report.skew_p99_ns == 7 * MS
    assert report.dropped == {"takktile": 0, "robot": 3}
    assert report.gaps == {"takktile": 0, "robot": 2} and report.reconnects["robot"] == 1
    assert report.stream_rate_hz["robot"] == pytest.approx(126 / 1.025, rel=1e-6)
    assert report.stage_p99_ns["sync"] == 100_000 and report.stage_p99_ns["lateness"] == 50_000
    lines = format_report(report, 100.0)
    assert lines[0].startswith("101 sync samples") and any(line.startswith("robot:") for line in lines)


def test_empty_report() -> None:
    report = TimingCollector(10 * MS).report([])
    assert (report.samples, report.effective_rate_hz, report.duration_s) == (0, 0.0, 0.0)
