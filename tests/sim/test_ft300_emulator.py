"""The emulated FT300 at its wire: raw pyserial on the pty, bytes checked against the documents."""

from __future__ import annotations

import itertools
import statistics
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import serial  # type: ignore[import-untyped]

from recorder.ft300_frames import (
    FRAME_BYTES,
    STREAM_HEADER,
    crc16_modbus,
    read_request,
    with_crc,
    write_request,
)
from sim.ft300 import EmulatedFt300, Ft300EmulatorConfig

WRENCH = (1.23, -4.56, 78.9, 0.123, -0.456, 1.5)
START = write_request(410, (0x0200,))

MakeEmulator = Callable[..., EmulatedFt300]


@pytest.fixture
def make_emulator(tmp_path: Path) -> Iterator[MakeEmulator]:
    made: list[EmulatedFt300] = []

    def make(**overrides: object) -> EmulatedFt300:
        overrides.setdefault("latency_timer_ms", 1.0)
        overrides.setdefault("link", tmp_path / f"ft300-{len(made)}")
        emulator = EmulatedFt300(Ft300EmulatorConfig(**overrides), wrench=lambda t: WRENCH).start()  # type: ignore[arg-type]
        made.append(emulator)
        return emulator

    yield make
    for emulator in made:
        emulator.stop()


@pytest.fixture
def open_port() -> Iterator[Callable[[str], serial.Serial]]:
    ports: list[serial.Serial] = []

    def open_(path: str) -> serial.Serial:
        port = serial.Serial(path, 19200, timeout=0.05)
        ports.append(port)
        return port

    yield open_
    for port in ports:
        port.close()


def read_for(port: serial.Serial, seconds: float) -> list[tuple[int, bytes]]:
    """(receive time, chunk) of every read that returned bytes within `seconds`."""
    chunks = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        data = port.read(max(1, port.in_waiting))
        if data:
            chunks.append((time.monotonic_ns(), data))
    return chunks


def read_frames(port: serial.Serial, count: int, *, timeout_s: float) -> bytes:
    """What the port delivers until it holds `count` frames, or `timeout_s` has passed (a starved
    machine may take longer than the sensor's own pace; a stream that never resumes still fails)."""
    data = b""
    end = time.monotonic() + timeout_s
    while len(frames_in(data)) < count and time.monotonic() < end:
        data += port.read(max(1, port.in_waiting))
    return data


def frames_in(data: bytes) -> list[bytes]:
    out = []
    at = data.find(STREAM_HEADER)
    while at >= 0 and at + FRAME_BYTES <= len(data):
        out.append(data[at : at + FRAME_BYTES])
        at = data.find(STREAM_HEADER, at + FRAME_BYTES)
    return out


def transact(port: serial.Serial, request: bytes, expect: int, seconds: float = 0.5) -> bytes:
    port.write(request)
    reply = b""
    end = time.monotonic() + seconds
    while len(reply) < expect and time.monotonic() < end:
        reply += port.read(expect - len(reply))
    return reply


def test_identity_registers_answer_with_a_valid_crc(make_emulator: MakeEmulator, open_port) -> None:
    port = open_port(make_emulator(serial_number=1234, firmware=(3, 2, 7), production_year=2021).port)
    reply = transact(port, read_request(500, 3), 11)
    assert reply[:3] == bytes((9, 3, 6)) and reply[3:6] == b"FTS"
    assert tuple(reply[6:9]) == (3, 2, 7)
    assert crc16_modbus(reply[:-2]) == int.from_bytes(reply[-2:], "little")
    serial_reply = transact(port, read_request(510, 4), 13)
    number = int.from_bytes(serial_reply[9:11], "big") << 16 | int.from_bytes(serial_reply[7:9], "big")
    assert number == 1234
    year = transact(port, read_request(514, 1), 7)
    assert int.from_bytes(year[3:5], "big") == 2021


def test_unknown_register_is_a_modbus_exception(make_emulator: MakeEmulator, open_port) -> None:
    port = open_port(make_emulator().port)
    reply = transact(port, read_request(600, 1), 5)
    assert reply == with_crc(bytes((9, 0x83, 2)))


def test_bad_crc_and_other_slaves_get_no_answer(make_emulator: MakeEmulator, open_port) -> None:
    port = open_port(make_emulator().port)
    damaged = bytearray(read_request(500, 3))
    damaged[-1] ^= 0xFF
    assert transact(port, bytes(damaged), 11, seconds=0.2) == b""
    assert transact(port, read_request(500, 3, slave=10), 11, seconds=0.2) == b""
    assert len(transact(port, read_request(500, 3), 11)) == 11  # still listening


def test_start_is_answered_then_frames_stream_at_100_hz(make_emulator: MakeEmulator, open_port) -> None:
    port = open_port(make_emulator().port)
    port.write(START)
    data = b"".join(chunk for _, chunk in read_for(port, 1.0))
    assert data.startswith(with_crc(bytes((9, 16, 0x01, 0x9A, 0x00, 0x01))))
    frames = frames_in(data[8:])
    assert 80 <= len(frames) <= 110
    for frame in frames:
        assert crc16_modbus(frame[:14]) == int.from_bytes(frame[14:], "little")
    counts = [int.from_bytes(frames[0][2 + 2 * i : 4 + 2 * i], "little", signed=True) for i in range(6)]
    assert counts == [123, -456, 7890, 123, -456, 1500]


def test_while_streaming_modbus_is_ignored_and_ff_bytes_stop_it(
    make_emulator: MakeEmulator, open_port
) -> None:
    emulator = make_emulator()
    port = open_port(emulator.port)
    port.write(START)
    read_for(port, 0.2)
    port.write(read_request(500, 3))
    assert not any(b"FTS" in c for _, c in read_for(port, 0.2))  # no answer within the stream
    port.write(b"\xff" * 50)
    read_for(port, 0.1)  # what was on the line already
    assert read_for(port, 0.3) == []
    assert not emulator.streaming and emulator.stops == 1
    assert len(transact(port, read_request(500, 3), 11)) == 11  # Modbus again


def test_a_few_ff_bytes_do_not_stop_the_stream(make_emulator: MakeEmulator, open_port) -> None:
    emulator = make_emulator()
    port = open_port(emulator.port)
    port.write(START)
    read_for(port, 0.1)
    port.write(b"\xff" * 5)
    assert len(frames_in(b"".join(c for _, c in read_for(port, 0.3)))) >= 20
    assert emulator.streaming


def arrival_intervals_ms(chunks: list[tuple[int, bytes]]) -> list[float]:
    """Intervals between deliveries (reads less than 2 ms apart are one delivery: a read of one
    byte, then the rest)."""
    starts: list[int] = []
    for t, _ in chunks:
        if not starts or t - starts[-1] > 2_000_000:
            starts.append(t)
    return [(b - a) / 1e6 for a, b in itertools.pairwise(starts)]


def test_default_adapter_delivers_in_16_ms_bursts(make_emulator: MakeEmulator, open_port) -> None:
    emulator = make_emulator(latency_timer_ms=Ft300EmulatorConfig().latency_timer_ms)
    assert emulator.config.latency_timer_ms == 16.0  # a fresh FTDI adapter
    port = open_port(emulator.port)
    port.write(START)
    chunks = read_for(port, 1.5)
    assert 13 <= statistics.median(arrival_intervals_ms(chunks)) <= 20
    # Bursts split frames: some chunks end mid-frame.
    assert any(len(c) % FRAME_BYTES for _, c in chunks[1:])


def test_1_ms_adapter_delivers_each_frame_as_it_ends(make_emulator: MakeEmulator, open_port) -> None:
    port = open_port(make_emulator(latency_timer_ms=1.0).port)
    port.write(START)
    chunks = read_for(port, 1.0)
    assert len(frames_in(b"".join(c for _, c in chunks))) >= 80
    # At 19200 baud a frame takes 8.3 ms on the line: a 1 ms adapter hands it over in pieces.
    assert statistics.median(arrival_intervals_ms(chunks)) <= 5


def test_unplug_fails_the_port_and_the_sensor_keeps_streaming(make_emulator: MakeEmulator, open_port) -> None:
    emulator = make_emulator()
    port = open_port(emulator.port)
    port.write(START)
    read_for(port, 0.1)
    emulator.unplug()
    with pytest.raises(serial.SerialException):
        read_for(port, 0.3)
    assert not Path(emulator.port).exists()
    assert emulator.streaming
    emulator.replug()
    again = open_port(emulator.port)
    assert len(frames_in(read_frames(again, 15, timeout_s=5.0))) >= 15


def test_stall_sends_nothing_for_its_duration(make_emulator: MakeEmulator, open_port) -> None:
    emulator = make_emulator()
    port = open_port(emulator.port)
    port.write(START)
    read_for(port, 0.1)
    emulator.stall(0.4)
    read_for(port, 0.05)
    assert read_for(port, 0.25) == []
    time.sleep(0.15)
    assert len(frames_in(b"".join(c for _, c in read_for(port, 0.3)))) >= 15
    assert emulator.frames_stalled >= 30


def test_corrupt_crc_and_garbage_reach_the_line(make_emulator: MakeEmulator, open_port) -> None:
    emulator = make_emulator()
    port = open_port(emulator.port)
    port.write(START)
    read_for(port, 0.1)
    emulator.corrupt_next_crc()
    emulator.inject_garbage(b"\x00garbage\x20")
    data = b"".join(c for _, c in read_for(port, 0.3))
    assert b"\x00garbage\x20" in data
    bad = [f for f in frames_in(data) if crc16_modbus(f[:14]) != int.from_bytes(f[14:], "little")]
    assert len(bad) == 1
