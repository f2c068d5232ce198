"""StreamHandler: buffering, sequence numbers, gaps, overflow, loss and reconnection."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest

from recorder.clock import VirtualClock
from recorder.handlers import HandlerConfig, IntervalGapDetector, StreamHandler
from recorder.sources import ListReplaySource
from tests.recorder.fakes import QueueSource, Tick

FAST = HandlerConfig(read_timeout_ms=5, reconnect_initial_s=0.001, reconnect_max_s=0.004)


def wait_for(condition: Callable[[], bool], timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.001)


@pytest.fixture
def source() -> QueueSource:
    return QueueSource("fake")


def running(handler: StreamHandler[Tick]) -> StreamHandler[Tick]:
    handler.start()
    return handler


def test_reader_thread_numbers_and_buffers_in_order(source: QueueSource) -> None:
    handler: StreamHandler[Tick] = StreamHandler(source, config=FAST)  # type: ignore[arg-type]
    handler.start()
    try:
        for i in range(50):
            source.put(Tick(1000 * i, i))
        wait_for(lambda: handler.stats().received == 50)
        items = handler.drain()
        assert [it.seq for it in items] == list(range(50))
        assert [it.value.value for it in items] == list(range(50))
        assert [it.receive_ns for it in items] == [1000 * i for i in range(50)]
        assert handler.drain() == []
        latest = handler.latest()
        assert latest is not None and latest.seq == 49  # latest survives draining
    finally:
        handler.stop()
    assert not handler.running


def test_latest_respects_max_age() -> None:
    clock = VirtualClock(0)
    handler: StreamHandler[Tick] = StreamHandler(
        ListReplaySource("replay", [Tick(100), Tick(200)]), clock=clock
    )
    assert handler.latest() is None
    handler.pump(1_000)
    clock.advance_to(1_000)
    item = handler.latest(max_age_ns=800)
    assert item is not None and item.receive_ns == 200
    assert handler.latest(max_age_ns=799) is None


def test_full_buffer_drops_oldest_and_counts(source: QueueSource) -> None:
    handler: StreamHandler[Tick] = StreamHandler(
        ListReplaySource("replay", [Tick(i) for i in range(10)]),
        config=HandlerConfig(capacity=4),
    )
    handler.pump(100)
    items = handler.drain()
    assert [it.seq for it in items] == [6, 7, 8, 9]
    stats = handler.stats()
    assert stats.dropped == 6 and stats.received == 10
    events = handler.take_events()
    assert [e.kind for e in events] == ["overflow"]
    assert handler.take_events() == []


def test_gap_detector_counts_missing_samples() -> None:
    stamps = [0, 10, 20, 60, 70, 71, 72, 200]  # 3 missing before 60, 12 before 200
    handler: StreamHandler[Tick] = StreamHandler(
        ListReplaySource("t", [Tick(t) for t in stamps]), gap_detector=IntervalGapDetector(10)
    )
    handler.pump(1_000)
    stats = handler.stats()
    assert stats.gaps == 2
    assert stats.missed == 3 + 12
    gaps = [e for e in handler.take_events() if e.kind == "gap"]
    assert [(e.count, e.stamp_ns) for e in gaps] == [(3, 60), (12, 200)]


def test_lost_device_is_retried_until_it_returns(source: QueueSource) -> None:
    handler: StreamHandler[Tick] = StreamHandler(source, config=FAST)  # type: ignore[arg-type]
    handler.start()
    try:
        source.put(Tick(1))
        wait_for(lambda: handler.stats().received == 1)
        source.lose()
        wait_for(lambda: not handler.connected)
        wait_for(lambda: source.reconnect_attempts >= 3)  # keeps trying, with back-off
        source.restore()
        wait_for(lambda: handler.connected)
        source.put(Tick(2))
        wait_for(lambda: handler.stats().received == 2)
    finally:
        handler.stop()
    stats = handler.stats()
    assert (stats.losses, stats.reconnects, stats.connected) == (1, 1, True)
    kinds = [e.kind for e in handler.take_events()]
    assert kinds == ["lost", "reconnected"]
    assert [it.seq for it in handler.drain()] == [0, 1]


def test_unexpected_error_stops_the_reader_and_is_kept() -> None:
    class Broken(QueueSource):
        def read(self, timeout_ms: int) -> object | None:
            raise ZeroDivisionError("bug")

    handler: StreamHandler[Tick] = StreamHandler(Broken("b"), config=FAST)  # type: ignore[arg-type]
    handler.start()
    wait_for(lambda: not handler.running)
    assert isinstance(handler.failure, ZeroDivisionError)
    assert [e.kind for e in handler.take_events()] == ["failed"]


def test_pump_reads_only_up_to_the_deadline() -> None:
    handler: StreamHandler[Tick] = StreamHandler(ListReplaySource("r", [Tick(t) for t in (5, 10, 15)]))
    assert handler.pump(9) == 1
    assert handler.pump(10) == 1
    assert not handler.exhausted
    assert handler.pump(100) == 1
    assert handler.exhausted
    with pytest.raises(TypeError, match="ReplaySource"):
        StreamHandler(QueueSource()).pump(0)


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="capacity"):
        HandlerConfig(capacity=0)
    with pytest.raises(ValueError, match="back-off"):
        HandlerConfig(reconnect_initial_s=2.0, reconnect_max_s=1.0)
