"""The live view: a full queue drops instead of blocking, an absent viewer never reaches the caller."""

from __future__ import annotations

import logging
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pyarrow as pa  # type: ignore[import-untyped]
import pytest
from rerun.chunk import RrdReader

from sim.synthetic_maneuver import messages, script, trial_info
from tests.viewer.conftest import rows_by_entity
from viewer import LiveView, LiveViewConfig, ViewerError, grpc_url, viewer_executable
from viewer import entities as ent
from viewer.process import port_open, stop_process

START_NS = 1_800_000_000_000_000_000


def _samples(n: int) -> list[tuple[int, Any, Any]]:
    return list(messages(script(), START_NS))[:n]


def test_full_queue_drops_and_counts_instead_of_blocking() -> None:
    view = LiveView(LiveViewConfig(queue_size=4))  # not started: nothing drains the queue
    results = [view.offer(sync) for _, sync, _ in _samples(10)]
    assert results == [True] * 4 + [False] * 6
    assert view.dropped == 6
    assert view.offer_state(_samples(1)[0][2]) is False
    assert view.dropped == 7


def test_unreachable_viewer_warns_once_and_never_raises(
    closed_port: int, caplog: pytest.LogCaptureFixture
) -> None:
    config = LiveViewConfig(url=grpc_url(closed_port), batch_interval_s=0.01, retry_interval_s=0.02)
    view = LiveView(config)
    with caplog.at_level(logging.WARNING, logger="viewer.live"):
        view.start()
        assert view.wait_ready(5.0)
        assert view.status == "offline"
        accepted = 0
        for _, sync, state in _samples(300):
            accepted += view.offer(sync)
            view.offer_state(state)
        view.stop(timeout_s=5.0)
    assert view.sent == 0
    assert view.status == "stopped"
    assert accepted + view.dropped == 300
    assert view.discarded + view.dropped == 600  # every message consumed or dropped, none stuck
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert f"no Rerun viewer at {grpc_url(closed_port)}" in warnings[0].getMessage()


@pytest.fixture
def silent_listener() -> Iterator[int]:
    """A loopback TCP port that accepts connections and never speaks gRPC (a hung viewer)."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = int(server.getsockname()[1])
    stop = threading.Event()

    def accept() -> None:
        server.settimeout(0.05)
        held = []
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except TimeoutError:
                continue
        for conn in held:
            conn.close()

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield port
    stop.set()
    thread.join(2.0)
    server.close()


def test_hung_viewer_does_not_reach_the_caller(silent_listener: int) -> None:
    view = LiveView(LiveViewConfig(url=grpc_url(silent_listener), batch_interval_s=0.01))
    view.start()
    results = {view.offer(sync) for _, sync, _ in _samples(200)}
    view.stop(timeout_s=0.5)  # returns even though rerun may still be trying to connect
    assert results <= {True, False}
    assert view.status == "stopped"


def test_saved_live_view_holds_every_sample(tmp_path: Path) -> None:
    out = tmp_path / "live.rrd"
    n = 300
    config = LiveViewConfig(sink="save", save_path=out, trial=trial_info("live"), batch_interval_s=0.01)
    with LiveView(config) as view:
        assert view.wait_ready(10.0)
        assert view.status == "live"
        for _, sync, state in _samples(n):
            view.offer_state(state)
            view.offer(sync)
    view.stop(timeout_s=10.0)
    assert view.dropped == 0
    assert view.sent == 2 * n
    rows = rows_by_entity(out)
    for entity in (ent.PRESSURE_KPA, ent.TAXELS, ent.SPEED, ent.SLIP_SERIES, ent.FORCE_TARGET):
        assert rows[entity] == n
    assert rows[ent.PHASE_STATE] == 4  # approach, settle, static, slide within the first 300
    assert 1 <= rows[ent.SLIP_STATE] <= 4  # changes only, across batches


@pytest.fixture
def grpc_server() -> Iterator[int]:
    """A real Rerun gRPC server (`rerun --serve-grpc`, no window) on a free loopback port."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    command = [str(viewer_executable()), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(200):
            if port_open("127.0.0.1", port):
                break
            time.sleep(0.05)
        yield port
    finally:
        stop_process(process)


def test_streams_to_a_running_server(grpc_server: int, caplog: pytest.LogCaptureFixture) -> None:
    view = LiveView(
        LiveViewConfig(url=grpc_url(grpc_server), trial=trial_info("live"), batch_interval_s=0.01)
    )
    with caplog.at_level(logging.WARNING, logger="viewer.live"):
        view.start()
        assert view.wait_ready(10.0)
        assert view.status == "live"
        for _, sync, state in _samples(200):
            view.offer(sync)
            view.offer_state(state)
        view.stop(timeout_s=10.0)
    assert (view.sent, view.dropped, view.discarded) == (400, 0, 0)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_recorder_and_executor_records_are_accepted(tmp_path: Path) -> None:
    """Sync records with the robot state nested (no header) and plain records with stamp_ns only."""
    out = tmp_path / "records.rrd"
    samples = _samples(120)
    results = [
        SimpleNamespace(
            seq=s.seq, takktile_seq=s.takktile_seq, stamp_ns=s.stamp_ns, mode="interpolate",
            robot=SimpleNamespace(valid=True, seq=s.seq, age_ns=0, skew_ns=0, bracketed=True,
                                  tcp_pose=tuple(s.tcp_pose), tcp_speed=tuple(s.tcp_speed),
                                  tcp_force=tuple(s.tcp_force)),
            pressure_kpa=tuple(s.pressure_kpa), pressure_zeroed_kpa=tuple(s.pressure_zeroed_kpa),
            pressure_zeroed_counts=tuple(s.pressure_zeroed_counts), temperature_c=tuple(s.temperature_c),
        )
        for _, s, _ in samples
    ]  # fmt: skip
    cycles = [SimpleNamespace(stamp_ns=st.stamp_ns, phase=st.phase, target_force_n=5.0, measured_force_n=4.9)
              for _, _, st in samples]  # fmt: skip
    offset = 1_000_000_000
    with LiveView(LiveViewConfig(sink="save", save_path=out, wall_offset_ns=offset)) as view:
        assert view.wait_ready(10.0)
        for result, cycle in zip(results, cycles, strict=True):
            view.offer(result)
            view.offer_state(cycle)
    view.stop(timeout_s=10.0)
    assert (view.sent, view.dropped) == (240, 0)
    rows = rows_by_entity(out)
    assert rows[ent.PRESSURE_KPA] == rows[ent.FORCE_TARGET] == 120
    for chunk in RrdReader(out).stream():
        if chunk.entity_path == ent.PRESSURE_KPA and not chunk.is_static:
            host = chunk.to_record_batch().column(ent.HOST_TIME).cast(pa.int64()).to_numpy()
            seq = chunk.to_record_batch().column(ent.SAMPLE).to_numpy()
            assert (host == np.asarray([results[k].stamp_ns for k in seq]) + offset).all()


def test_starting_twice_is_an_error() -> None:
    view = LiveView(LiveViewConfig(sink="save", save_path=Path("/nonexistent-dir/x.rrd")))
    view.start()
    try:
        with pytest.raises(ViewerError, match="already started"):
            view.start()
    finally:
        view.stop()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sink": "tcp"}, "sink must be one of connect, spawn, save"),
        ({"sink": "save"}, "needs save_path"),
        ({"url": "localhost"}, "url must look like rerun\\+http://HOST:PORT/proxy"),
        ({"queue_size": 0}, "queue_size must be >= 1"),
        ({"batch_interval_s": 0.0}, "batch_interval_s must be a finite number > 0"),
        ({"sensor_to_tcp": (0.0,)}, "sensor_to_tcp must be 6 numbers"),
    ],
)
def test_config_is_validated(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ViewerError, match=message):
        LiveViewConfig(**kwargs)  # type: ignore[arg-type]
