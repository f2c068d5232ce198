"""Ft300UrcapDriver over real TCP on loopback, the emulated URCap stream server."""

from __future__ import annotations

import itertools
import socket
import time
from collections.abc import Callable, Iterator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from recorder.errors import (
    DeviceLostError,
    DeviceNotFoundError,
    RecorderConfigError,
    RecorderError,
)
from recorder.ft300 import WrenchSample
from recorder.ft300_urcap import Ft300UrcapConfig, Ft300UrcapDriver
from recorder.ft300_urcap_text import MAX_TUPLE_BYTES, TupleParser, Wrench, format_tuple
from recorder.handlers import HandlerConfig, IntervalGapDetector, StreamHandler
from recorder.sources import Source
from sim.ft300_urcap import EmulatedUrcap, UrcapEmulatorConfig
from tests.wait import wait_until

WRENCH: Wrench = (1.23, -4.56, 78.9, 0.123, -0.456, 1.5)

# -- the text format -----------------------------------------------------------------------


def test_tuple_format_and_exact_values() -> None:
    text = format_tuple(WRENCH)
    assert text == b"(1.23 , -4.56 , 78.90 , 0.123 , -0.456 , 1.500)"
    assert TupleParser().feed(text) == [WRENCH]


def test_glued_tuples_split_reads_and_whitespace() -> None:
    parser = TupleParser()
    data = format_tuple(WRENCH) + format_tuple((0, 0, 0, 0, 0, 0)) + b"\r\n" + b"( 1,2 ,3,4e1, -5., .6 )"
    wrenches = [w for byte in data for w in parser.feed(bytes((byte,)))]
    assert wrenches == [WRENCH, (0.0,) * 6, (1.0, 2.0, 3.0, 40.0, -5.0, 0.6)]
    assert parser.tuples == 3 and parser.skipped_bytes == 0 and parser.malformed == 0


def test_garbage_is_skipped_and_a_cut_tuple_does_not_swallow_the_next() -> None:
    parser = TupleParser()
    cut = format_tuple(WRENCH)[:20]  # a tuple cut short, as after a lost segment
    data = b"\x00\xffjunk) " + cut + format_tuple(WRENCH) + b"tail"
    assert parser.feed(data) == [WRENCH]
    assert parser.malformed == 1
    assert parser.skipped_bytes == len(b"\x00\xffjunk)") + len(cut) + len(b"tail")


@pytest.mark.parametrize(
    ("body", "counter"),
    [
        (b"(nan , 0 , 0 , 0 , 0 , 0)", "non_finite"),
        (b"(1 , -inf , 0 , 0 , 0 , 0)", "non_finite"),
        (b"(1e999 , 0 , 0 , 0 , 0 , 0)", "non_finite"),
        (b"(1_000 , 0 , 0 , 0 , 0 , 0)", "malformed"),  # float() would take it
        (b"(1.2.3 , 0 , 0 , 0 , 0 , 0)", "malformed"),
        (b"(0x10 , 0 , 0 , 0 , 0 , 0)", "malformed"),
        (b"( , 0 , 0 , 0 , 0 , 0)", "malformed"),
        (b"(1 , 2 , 3 , 4 , 5)", "malformed"),
        (b"(1 , 2 , 3 , 4 , 5 , 6 , 7)", "malformed"),
    ],
)
def test_bad_tuples_are_dropped_and_counted(body: bytes, counter: str) -> None:
    parser = TupleParser()
    assert parser.feed(body + format_tuple(WRENCH)) == [WRENCH]
    assert getattr(parser, counter) == 1 and parser.tuples == 1
    assert parser.skipped_bytes == len(body)


def test_an_unclosed_parenthesis_is_dropped_once_too_long() -> None:
    parser = TupleParser()
    assert parser.feed(b"(" + b"7" * MAX_TUPLE_BYTES) == []
    assert parser.malformed == 1
    assert parser.feed(format_tuple(WRENCH)) == [WRENCH]


counts = st.integers(min_value=-30000, max_value=30000)
wrenches = st.tuples(counts, counts, counts, counts, counts, counts).map(
    lambda c: (c[0] / 100, c[1] / 100, c[2] / 100, c[3] / 1000, c[4] / 1000, c[5] / 1000)
)
garbage = st.binary(max_size=40).map(lambda b: b.replace(b")", b""))


@settings(max_examples=200, deadline=None)
@given(
    items=st.lists(st.tuples(garbage, wrenches), min_size=1, max_size=12),
    cuts=st.lists(st.integers(min_value=0, max_value=2000), max_size=20),
)
def test_any_split_of_a_stream_with_garbage_yields_every_tuple(
    items: list[tuple[bytes, Wrench]], cuts: list[int]
) -> None:
    stream = b"".join(g + format_tuple(w) for g, w in items)
    bounds = sorted({0, len(stream), *(c % (len(stream) + 1) for c in cuts)})
    parser = TupleParser()
    out = [w for a, b in itertools.pairwise(bounds) for w in parser.feed(stream[a:b])]
    assert out == [w for _, w in items]


def test_config_is_validated() -> None:
    with pytest.raises(RecorderConfigError, match="controller's address"):
        Ft300UrcapConfig()
    with pytest.raises(RecorderConfigError, match="3 periods"):
        Ft300UrcapConfig(host="h", silence_ms=20)
    with pytest.raises(RecorderConfigError, match=r"1\.\.65535"):
        Ft300UrcapConfig(host="h", port=0)


# -- the driver on the emulator ------------------------------------------------------------

MakeRig = Callable[..., tuple[EmulatedUrcap, Ft300UrcapDriver]]


@pytest.fixture
def make_rig() -> Iterator[MakeRig]:
    made: list[tuple[EmulatedUrcap, Ft300UrcapDriver]] = []

    def make(
        *, emulator: dict[str, object] | None = None, **driver: object
    ) -> tuple[EmulatedUrcap, Ft300UrcapDriver]:
        emu = EmulatedUrcap(UrcapEmulatorConfig(**emulator or {}), wrench=lambda t: WRENCH).start()  # type: ignore[arg-type]
        # Patient with a loaded test machine: two shared cores may hold a thread back for 100s of ms.
        driver.setdefault("silence_ms", 1000)
        drv = Ft300UrcapDriver(Ft300UrcapConfig(host=emu.host, port=emu.port, **driver))  # type: ignore[arg-type]
        made.append((emu, drv))
        return emu, drv

    yield make
    for emu, drv in made:
        drv.close()
        emu.stop()
        assert emu.failure is None


def read_for(driver: Ft300UrcapDriver, seconds: float) -> list[WrenchSample]:
    samples = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sample = driver.read(50)
        if sample is not None:
            samples.append(sample)
    return samples


def read_n(driver: Ft300UrcapDriver, n: int) -> list[WrenchSample]:
    """The next `n` samples, however long a loaded machine takes to read them."""
    samples: list[WrenchSample] = []

    def enough() -> bool:
        sample = driver.read(50)  # blocks up to 50 ms for the next one
        if sample is not None:
            samples.append(sample)
        return len(samples) >= n

    wait_until(enough, what=f"{n} samples", poll_s=0)
    return samples


def mean_interval_ms(samples: list[WrenchSample]) -> float:
    """Mean receive interval: the sender's rate, however the reader's delays bunched the samples."""
    return (samples[-1].receive_ns - samples[0].receive_ns) / 1e6 / (len(samples) - 1)


def test_driver_is_a_source_and_streams_at_100_hz(make_rig: MakeRig) -> None:
    _emu, driver = make_rig()
    assert isinstance(driver, Source) and driver.name == "ft300"
    driver.connect()
    samples = read_n(driver, 200)
    assert 9.0 <= mean_interval_ms(samples) <= 11.0
    assert [s.seq for s in samples] == list(range(samples[0].seq, samples[0].seq + len(samples)))
    assert all(s.wrench == WRENCH for s in samples)  # exact: the text holds 0.01 N and 0.001 N·m
    assert driver.stats().malformed == 0 and driver.stats().skipped_bytes == 0


def test_samples_are_stamped_at_receipt_on_the_host_clock(make_rig: MakeRig) -> None:
    _, driver = make_rig()
    driver.connect()
    before = time.monotonic_ns()
    sample = driver.read(500)
    assert sample is not None
    assert before - 50_000_000 <= sample.receive_ns <= time.monotonic_ns()


def test_split_writes_and_garbage_cost_nothing_but_the_garbage(make_rig: MakeRig) -> None:
    emu, driver = make_rig(emulator={"split_writes": True})
    driver.connect()
    read_for(driver, 0.2)
    emu.inject_garbage("\x00\xff(((\r\nnot a tuple) 1 , 2")
    samples = read_n(driver, 30)
    stats = driver.stats()
    assert all(s.wrench == WRENCH for s in samples)
    assert stats.malformed >= 1 and stats.skipped_bytes >= 20


def test_a_short_stall_is_a_timeout_and_a_long_one_device_loss(make_rig: MakeRig) -> None:
    emu, driver = make_rig(silence_ms=600)
    driver.connect()
    read_for(driver, 0.2)
    emu.stall(0.25)
    results = [driver.read(50) for _ in range(12)]  # ~0.6 s
    assert None in results and results[-1] is not None  # a gap, then tuples again
    emu.stall(3.0)
    with pytest.raises(DeviceLostError, match=r"no valid tuple for \d+ ms.*teach pendant") as lost:
        read_for(driver, 2.0)
    assert isinstance(lost.value, ConnectionError) and isinstance(lost.value, RecorderError)
    with pytest.raises(DeviceLostError, match="not connected"):
        driver.read(10)
    wait_until(lambda: not emu.stalled, what="not emu.stalled")
    driver.reconnect()
    assert driver.read(500) is not None


def test_drop_is_device_loss_and_reconnect_works(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    seq_before = read_for(driver, 0.2)[-1].seq
    emu.drop()
    with pytest.raises(DeviceLostError, match=r"closed the FT300 stream"):
        read_for(driver, 1.0)
    driver.reconnect()
    samples = read_n(driver, 15)
    assert samples[0].seq > seq_before
    assert driver.stats().connects == 2 and emu.accepted == 2


def test_refused_connect_names_the_address_and_the_pendant() -> None:
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there now
    driver = Ft300UrcapDriver(Ft300UrcapConfig(host="127.0.0.1", port=port))
    with pytest.raises(DeviceNotFoundError, match=rf"127\.0\.0\.1:{port} refused.*URCap.*teach pendant"):
        driver.connect()
    with pytest.raises(DeviceLostError, match="not connected"):
        driver.read(10)


def drain(client: socket.socket) -> bytes:
    """Everything the client receives until the line is quiet for 0.3 s (10 s at most)."""
    client.settimeout(0.3)
    data = b""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        try:
            data += client.recv(65536)
        except TimeoutError:
            return data
    raise AssertionError("the emulator kept sending while stalled")


def test_a_client_that_does_not_read_loses_whole_tuples_only() -> None:
    config = UrcapEmulatorConfig(send_buffer_bytes=4096, backlog_bytes=512)
    with EmulatedUrcap(config, wrench=lambda t: WRENCH) as emu:
        client = socket.socket()
        client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        client.connect((emu.host, emu.port))
        try:
            wait_until(
                lambda: emu.tuples_dropped > 0, what="emu.tuples_dropped > 0"
            )  # the client reads nothing
            emu.stall(30.0)  # no new tuples: what was queued drains, then the line is quiet
            data = drain(client)
        finally:
            client.close()
        assert emu.failure is None
    parser = TupleParser()
    wrenches = parser.feed(data)
    assert len(wrenches) >= 20 and all(w == WRENCH for w in wrenches)
    assert parser.malformed == 0 and parser.skipped_bytes == 0


# -- the handler ---------------------------------------------------------------------------


def test_handler_records_a_gap_on_a_stall(make_rig: MakeRig) -> None:
    emu, driver = make_rig(silence_ms=1000)
    driver.connect()
    handler = StreamHandler(
        driver, config=HandlerConfig(read_timeout_ms=50), gap_detector=IntervalGapDetector(10_000_000)
    )
    handler.start()
    try:
        wait_until(lambda: handler.stats().received >= 30, what="handler.stats().received >= 30")
        emu.stall(0.3)
        time.sleep(0.35)
        received = handler.stats().received
        wait_until(
            lambda: handler.stats().received >= received + 30,
            what="handler.stats().received >= received + 30",
        )
    finally:
        handler.stop()
    stats = handler.stats()
    gaps = [e for e in handler.take_events() if e.kind == "gap"]
    assert stats.losses == 0 and stats.gaps >= 1
    assert any(20 <= e.count <= 45 for e in gaps)  # ~30 tuples the stall cost
    assert handler.failure is None


def test_handler_rides_out_a_drop(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    handler = StreamHandler(driver, config=HandlerConfig(read_timeout_ms=50, reconnect_max_s=0.2))
    handler.start()
    try:
        wait_until(lambda: handler.stats().received >= 20, what="handler.stats().received >= 20")
        emu.drop()
        wait_until(lambda: handler.stats().losses == 1, what="handler.stats().losses == 1")
        wait_until(lambda: handler.stats().reconnects == 1, what="handler.stats().reconnects == 1")
        received = handler.stats().received
        wait_until(
            lambda: handler.stats().received >= received + 20,
            what="handler.stats().received >= received + 20",
        )
    finally:
        handler.stop()
    kinds = [e.kind for e in handler.take_events()]
    assert "lost" in kinds and "reconnected" in kinds and "failed" not in kinds
    assert handler.failure is None
