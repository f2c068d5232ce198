"""Ft300Driver over real pyserial, the emulated FT300 behind a pseudo-terminal."""

from __future__ import annotations

import itertools
import logging
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from recorder.errors import (
    DeviceLostError,
    DeviceNotFoundError,
    DeviceTimeoutError,
    RecorderConfigError,
    RecorderError,
)
from recorder.ft300 import Ft300Config, Ft300Driver, WrenchSample
from recorder.ft300_frames import (
    StreamParser,
    crc16_modbus,
    encode_frame,
    firmware_string,
    serial_string,
    with_crc,
    write_request,
)
from recorder.ft300_latency import BurstDetector, read_latency_timer_ms, usb_serial_name
from recorder.handlers import HandlerConfig, IntervalGapDetector, StreamHandler
from recorder.sources import Source
from sim.ft300 import EmulatedFt300, Ft300EmulatorConfig
from tests.wait import wait_until

WRENCH = (1.23, -4.56, 78.9, 0.123, -0.456, 1.5)
COUNTS = (123, -456, 7890, 123, -456, 1500)

# -- framing -------------------------------------------------------------------------------


def test_crc_matches_the_modbus_check_value_and_robotiqs_example() -> None:
    assert crc16_modbus(b"123456789") == 0x4B37  # CRC-16/MODBUS check value
    # Robotiq's Modbus RTU example request and reply (gripper manual): CRC bytes 42 29 / 01 30.
    request = bytes.fromhex("091003E8000306090000FFFFFF")
    assert with_crc(request)[-2:] == bytes.fromhex("4229")
    assert with_crc(bytes.fromhex("091003E80003"))[-2:] == bytes.fromhex("0130")


def test_the_start_request_writes_0x0200_to_register_410() -> None:
    assert write_request(410, (0x0200,))[:-2] == bytes.fromhex("0910019A0001020200")


def test_frame_layout_and_scaling() -> None:
    frame = encode_frame(COUNTS)
    assert len(frame) == 16 and frame[:2] == b"\x20\x4e"
    assert frame[2:4] == (123).to_bytes(2, "little")
    (raw,) = StreamParser().feed(frame, 7)
    assert raw.receive_ns == 7 and raw.counts == COUNTS
    assert raw.forces_n == (1.23, -4.56, 78.9)
    assert raw.moments_nm == (0.123, -0.456, 1.5)
    (extreme,) = StreamParser().feed(encode_frame((-32768, 32767, 0, -32768, 32767, 0)), 0)
    assert extreme.forces_n[:2] == (-327.68, 327.67) and extreme.moments_nm[:2] == (-32.768, 32.767)


def test_parser_resynchronises_after_garbage_and_split_reads() -> None:
    parser = StreamParser()
    garbage = b"\x01\x20\x4e\x02\x20\xff" * 3  # including a false header
    data = garbage + encode_frame(COUNTS) + b"\x20" + encode_frame(COUNTS)
    frames = [f for byte in data for f in parser.feed(bytes((byte,)), 0)]
    assert [f.counts for f in frames] == [COUNTS, COUNTS]
    assert parser.skipped_bytes == len(garbage) + 1


def test_parser_drops_a_bad_crc_frame_and_counts_it() -> None:
    parser = StreamParser()
    bad = bytearray(encode_frame(COUNTS))
    bad[-1] ^= 0x01
    frames = parser.feed(encode_frame(COUNTS) + bytes(bad) + encode_frame(COUNTS), 0)
    assert len(frames) == 2
    assert parser.crc_errors == 1 and parser.skipped_bytes == 16


def test_identity_strings() -> None:
    assert firmware_string((0x4654, 0x5303, 0x0001)) == "FTS-3.0.1"
    assert serial_string((0x4654, 0x5300, 42, 0)) == "FTS-0042"
    assert serial_string((0x4654, 0x5300, 0, 0)) == ""


# -- the latency timer ---------------------------------------------------------------------


def test_latency_timer_is_read_through_udev_links(tmp_path: Path) -> None:
    (tmp_path / "dev").mkdir()
    (tmp_path / "dev" / "ttyUSB3").touch()
    by_id = tmp_path / "dev" / "serial" / "by-id"
    by_id.mkdir(parents=True)
    (by_id / "usb-FTDI_FT230X_DN01ABCD-if00-port0").symlink_to("../../ttyUSB3")
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB3").mkdir(parents=True)
    (sysfs / "ttyUSB3" / "latency_timer").write_text("16\n")
    port = str(by_id / "usb-FTDI_FT230X_DN01ABCD-if00-port0")
    assert usb_serial_name(port) == "ttyUSB3"
    assert read_latency_timer_ms(port, sysfs) == 16
    assert read_latency_timer_ms(str(tmp_path / "dev" / "ttyUSB3"), tmp_path / "nowhere") is None
    assert read_latency_timer_ms("/dev/pts/0", sysfs) is None


def test_burst_detector_ignores_a_steady_stream_and_sees_16_ms_bursts() -> None:
    steady = BurstDetector(window=50)
    assert all(steady.add(k * 10_000_000) is None for k in range(200))
    bursty = BurstDetector(window=50)
    reports = [bursty.add(((k * 10_000_000) // 16_000_000 + 1) * 16_000_000) for k in range(100)]
    report = next(r for r in reports if r is not None)
    assert report.median_arrival_interval_ms == 16.0 and 1.5 <= report.frames_per_arrival <= 1.7


def test_config_is_validated() -> None:
    with pytest.raises(RecorderConfigError, match="slave address"):
        Ft300Config(slave=0)
    with pytest.raises(RecorderConfigError, match="3 periods"):
        Ft300Config(silence_ms=20)


# -- the driver on the emulator ------------------------------------------------------------

MakeRig = Callable[..., tuple[EmulatedFt300, Ft300Driver]]


@pytest.fixture
def make_rig(tmp_path: Path) -> Iterator[MakeRig]:
    """An emulator (1 ms adapter unless told) behind tmp/ttyFT300 and a driver on that path."""
    made: list[tuple[EmulatedFt300, Ft300Driver]] = []

    def make(
        *, emulator: dict[str, object] | None = None, **driver: object
    ) -> tuple[EmulatedFt300, Ft300Driver]:
        options: dict[str, object] = {"latency_timer_ms": 1.0, "link": tmp_path / "ttyFT300"}
        options.update(emulator or {})
        emu = EmulatedFt300(Ft300EmulatorConfig(**options), wrench=lambda t: WRENCH).start()  # type: ignore[arg-type]
        driver.setdefault("stop_s", 0.1)
        # Patient with a loaded test machine: two shared cores may hold a thread back for 100s of ms.
        driver.setdefault("silence_ms", 1000)
        driver.setdefault("reply_timeout_ms", 1000)
        drv = Ft300Driver(Ft300Config(port=emu.port, **driver))  # type: ignore[arg-type]
        made.append((emu, drv))
        return emu, drv

    yield make
    for emu, drv in made:
        drv.close()
        emu.stop()
        assert emu.failure is None and emu.write_errors == [] and emu.overruns == 0


def read_for(driver: Ft300Driver, seconds: float) -> list[WrenchSample]:
    samples = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        sample = driver.read(50)
        if sample is not None:
            samples.append(sample)
    return samples


def read_n(driver: Ft300Driver, n: int) -> list[WrenchSample]:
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


def intervals_ms(samples: list[WrenchSample]) -> list[float]:
    return [(b.receive_ns - a.receive_ns) / 1e6 for a, b in itertools.pairwise(samples)]


def test_driver_is_a_source_and_streams_at_100_hz(make_rig: MakeRig) -> None:
    _emu, driver = make_rig()
    assert isinstance(driver, Source)
    driver.connect()
    assert driver.info.firmware == "FTS-3.0.1" and driver.info.serial == "FTS-0042"
    assert driver.info.production_year == 2019 and driver.info.latency_timer_ms is None
    samples = read_n(driver, 200)
    assert 9.0 <= mean_interval_ms(samples) <= 11.0
    assert [s.seq for s in samples] == list(range(samples[0].seq, samples[0].seq + len(samples)))
    assert all(s.wrench == WRENCH for s in samples)  # exact: counts / 100 and / 1000
    assert driver.latency_warning is None and not driver.stats().bursty


def test_samples_are_stamped_at_receipt_on_the_host_clock(make_rig: MakeRig) -> None:
    _, driver = make_rig()
    driver.connect()
    before = time.monotonic_ns()
    sample = driver.read(200)
    assert sample is not None
    assert before - 50_000_000 <= sample.receive_ns <= time.monotonic_ns()


def test_garbage_on_the_line_is_skipped(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    read_for(driver, 0.2)
    garbage = b"\x00\x20\x4e\x13\x37" + bytes(range(40))
    emu.inject_garbage(garbage)
    samples = read_n(driver, 40)
    assert all(s.wrench == WRENCH for s in samples)
    assert driver.stats().skipped_bytes >= len(garbage)
    # the stream carries on: no frame lost to the garbage
    assert [s.seq for s in samples] == list(range(samples[0].seq, samples[0].seq + len(samples)))


def test_a_bad_crc_frame_is_dropped_and_counted(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    before = read_for(driver, 0.2)
    emu.corrupt_next_crc()
    samples = before[-1:] + read_for(driver, 0.5)
    stats = driver.stats()
    assert stats.crc_errors == 1 and stats.skipped_bytes == 16
    assert all(s.wrench == WRENCH for s in samples)
    assert max(intervals_ms(samples)) >= 15  # one period missing


def test_a_short_stall_is_a_timeout_and_a_long_one_device_loss(make_rig: MakeRig) -> None:
    emu, driver = make_rig(silence_ms=600, reply_timeout_ms=500)
    driver.connect()
    read_for(driver, 0.2)
    for _ in range(3):  # again if a starved test read nothing while the sensor was stalled
        emu.stall(0.25)
        results = [driver.read(50) for _ in range(12)]  # ~0.6 s
        if None in results:
            break
    assert None in results and results[-1] is not None  # a gap, then frames again
    emu.stall(3.0)
    with pytest.raises(DeviceLostError, match=r"no valid frame for \d+ ms") as lost:
        read_for(driver, 1.5)
    assert isinstance(lost.value, ConnectionError) and isinstance(lost.value, RecorderError)
    with pytest.raises(DeviceTimeoutError, match="no Modbus reply from slave 9"):
        driver.reconnect()  # the sensor answers nothing while stalled
    wait_until(lambda: not emu.stalled, what="not emu.stalled")
    driver.reconnect()
    assert driver.read(200) is not None


def test_unplug_is_device_loss_and_reconnect_works_after_replug(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    seq_before = read_for(driver, 0.2)[-1].seq
    emu.unplug()
    with pytest.raises(DeviceLostError, match=r"lost: .*adapter unplugged"):
        read_for(driver, 0.5)
    with pytest.raises(DeviceNotFoundError, match="cannot open"):
        driver.reconnect()
    emu.replug()
    assert emu.streaming  # the sensor kept streaming meanwhile
    driver.reconnect()
    assert emu.stops == 1  # the driver stopped the stream it found before asking for identity
    samples = read_n(driver, 20)
    assert samples[0].seq > seq_before


def test_connect_stops_a_stream_left_running(make_rig: MakeRig) -> None:
    emu, driver = make_rig(emulator={"streaming_at_start": True})
    driver.connect()
    assert emu.stops == 1 and driver.info.firmware == "FTS-3.0.1"
    assert read_n(driver, 1)  # and streams again


def test_close_stops_the_stream(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    assert emu.streaming
    driver.close()
    wait_until(lambda: not emu.streaming, what="the stream stopped")
    driver.close()  # idempotent


def test_missing_port_names_the_adapter(tmp_path: Path) -> None:
    driver = Ft300Driver(Ft300Config(port=str(tmp_path / "ttyUSB9")))
    with pytest.raises(DeviceNotFoundError, match=r"cannot open .*ttyUSB9.*plugged in"):
        driver.connect()


def test_default_adapter_latency_is_detected_with_the_fix(
    make_rig: MakeRig, caplog: pytest.LogCaptureFixture
) -> None:
    _emu, driver = make_rig(emulator={"latency_timer_ms": Ft300EmulatorConfig().latency_timer_ms})
    driver.connect()
    with caplog.at_level(logging.WARNING, logger="recorder.ft300"):
        samples = read_n(driver, 200)
    assert [s.seq for s in samples] == list(
        range(samples[0].seq, samples[0].seq + len(samples))
    )  # every frame
    warning = driver.latency_warning
    # bursts every 16 ms: the adapter's timer (a starved reader sees them no more often, maybe less)
    every = re.search(r"frames every (\d+) ms", warning or "")
    assert warning is not None and every is not None and 16 <= int(every[1]) <= 40, warning
    assert "echo 1 | sudo tee /sys/bus/usb-serial/devices/ttyUSB0/latency_timer" in warning
    assert 'ATTR{latency_timer}="1"' in warning
    assert driver.stats().bursty
    assert [r.getMessage() for r in caplog.records if "bursts" in r.getMessage()] == [warning]


def test_sysfs_latency_timer_warns_at_connect(tmp_path: Path, make_rig: MakeRig) -> None:
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB0").mkdir(parents=True)
    (sysfs / "ttyUSB0" / "latency_timer").write_text("16\n")
    _, driver = make_rig(emulator={"link": tmp_path / "ttyUSB0"}, sysfs_root=sysfs)
    driver.connect()
    assert driver.info.latency_timer_ms == 16
    assert driver.latency_warning is not None and "latency timer at 16 ms" in driver.latency_warning
    assert "/sys/bus/usb-serial/devices/ttyUSB0/latency_timer" in driver.latency_warning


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
    assert any(20 <= e.count <= 45 for e in gaps)  # ~30 frames the stall cost
    assert handler.failure is None


def test_handler_rides_out_an_unplug(make_rig: MakeRig) -> None:
    emu, driver = make_rig()
    driver.connect()
    handler = StreamHandler(driver, config=HandlerConfig(read_timeout_ms=50, reconnect_max_s=0.2))
    handler.start()
    try:
        wait_until(lambda: handler.stats().received >= 20, what="handler.stats().received >= 20")
        emu.unplug()
        wait_until(lambda: handler.stats().losses == 1, what="handler.stats().losses == 1")
        time.sleep(0.3)
        emu.replug()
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
