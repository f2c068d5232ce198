"""The emulated TakkTile board, exercised through the real pyusb API (no driver in between)."""

from __future__ import annotations

import errno
import socket
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import usb.core
import usb.util

from recorder import mpl115a2
from sim.errors import SimConfigError
from sim.feed import WorldSample, decode, encode
from sim.takktile_board import EmulatedTakkTileBackend
from sim.takktile_chips import SensorBank
from sim.takktile_firmware import BoardConfig, packets
from sim.takktile_sources import ConstantSource, FeedSource, PressureSample, ScriptedSource
from sim.world_state import WorldState
from tests.wait import wait_until

VID, PID = 0x59E3, 0x74C7
VENDOR_IN = 0xC0
SCAN, CALIBRATION, TIMER, INFO = 0x5C, 0x6C, 0xC7, 0x00

MakeBackend = Callable[..., EmulatedTakkTileBackend]


@pytest.fixture
def make_backend() -> Iterator[MakeBackend]:
    made: list[EmulatedTakkTileBackend] = []

    def make(config: BoardConfig | None = None, source: object = None) -> EmulatedTakkTileBackend:
        backend = EmulatedTakkTileBackend(config, source)  # type: ignore[arg-type]
        made.append(backend)
        return backend

    yield make
    for backend in made:
        backend.close()


def find(backend: EmulatedTakkTileBackend) -> list[usb.core.Device]:
    return list(usb.core.find(find_all=True, idVendor=VID, idProduct=PID, backend=backend))


def start(dev: usb.core.Device, cca: int) -> None:
    assert list(dev.ctrl_transfer(VENDOR_IN, TIMER, cca, 0xFF, 1)) == [1]


def test_descriptors_as_pyusb_sees_them(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1"))
    (dev,) = find(backend)
    assert (dev.idVendor, dev.idProduct, dev.bcdUSB, dev.bcdDevice) == (VID, PID, 0x0110, 0x0200)
    assert (dev.bDeviceClass, dev.bMaxPacketSize0, dev.bNumConfigurations) == (0xFF, 64, 1)
    # The firmware's manufacturer string carries its C NUL; the product string does not.
    assert (dev.manufacturer, dev.product, dev.serial_number) == (
        "The Biorobotics Lab\x00",
        "TakkTile",
        "A1",
    )
    assert dev.iSerialNumber == 0xDC  # USE_INTERNAL_SERIAL
    cfg = dev.get_active_configuration()
    assert (cfg.bConfigurationValue, cfg.bmAttributes, cfg.bMaxPower) == (1, 0x80, 250)
    intf = cfg[(0, 0)]
    assert intf.bInterfaceClass == 0xFF
    endpoints = {e.bEndpointAddress: e for e in intf}
    assert set(endpoints) == {0x81, 0x02}
    assert usb.util.endpoint_type(endpoints[0x81].bmAttributes) == usb.util.ENDPOINT_TYPE_BULK
    assert (endpoints[0x81].wMaxPacketSize, endpoints[0x02].wMaxPacketSize) == (64, 32)
    raw = dev.ctrl_transfer(0x80, 0x06, 0x0100, 0, 18)
    assert bytes(raw[8:12]) == bytes([0xE3, 0x59, 0xC7, 0x74])
    assert len(dev.ctrl_transfer(0x80, 0x06, 0x0200, 0, 255)) == 32  # wTotalLength


def test_the_serial_number_is_the_chips_production_signature(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(seed=7))
    backend.add_board(BoardConfig(seed=8))
    serials = [d.serial_number for d in find(backend)]
    assert all(len(s) == 28 and all(ch in "0123456789ABCDEF" for ch in s) for s in serials)
    assert len(set(serials)) == 2
    dev = find(backend)[0]
    with pytest.raises(usb.core.USBError) as overflow:  # sent whole, whatever wLength asks
        dev.ctrl_transfer(0x80, 0x06, 0x03DC, 0x0409, 4)
    assert overflow.value.errno == errno.EOVERFLOW
    assert len(dev.ctrl_transfer(0x80, 0x06, 0x0301, 0x0409, 4)) == 4  # other strings are cut


def test_several_boards_enumerate_with_their_serials(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="B2"))
    backend.add_board(BoardConfig(serial="A1"))
    devices = find(backend)
    assert sorted(d.serial_number for d in devices) == ["A1", "B2"]
    assert len({d.address for d in devices}) == 2
    with pytest.raises(SimConfigError, match="serial 'A1' exists"):
        backend.add_board(BoardConfig(serial="A1"))


def test_vendor_requests(make_backend: MakeBackend) -> None:
    alive_map = (0x3F, 0x05, 0, 0, 0, 0, 0, 0)
    config = BoardConfig(serial="A1", alive_map=alive_map, coefficient_buffer_bug=False)
    backend = make_backend(config)
    (dev,) = find(backend)
    assert list(dev.ctrl_transfer(VENDOR_IN, SCAN, 0, 0, 8)) == [0x3F, 0x05, 0, 0, 0, 0, 0, 0]
    assert bytes(dev.ctrl_transfer(VENDOR_IN, INFO, 0, 0, 64)) == b"1.0\x00"  # sizeof() of a C string
    assert bytes(dev.ctrl_transfer(VENDOR_IN, INFO, 0, 1, 64)) == b"sim-7439576\x00"
    with pytest.raises(usb.core.USBError) as overflow:  # vendor replies ignore wLength
        dev.ctrl_transfer(VENDOR_IN, SCAN, 0, 0, 4)
    assert overflow.value.errno == errno.EOVERFLOW
    bank = backend.board().bank
    assert bank.alive == [(0, c) for c in range(6)] + [(1, 0), (1, 2)]
    raw = b"".join(bytes(dev.ctrl_transfer(VENDOR_IN, CALIBRATION, c, r, 8)) for r, c in bank.alive)
    decoded = mpl115a2.decode_coefficients(raw)
    assert np.array_equal(decoded.a0, bank.coefficients.a0)
    assert np.array_equal(decoded.c12, bank.coefficients.c12)
    assert bytes(dev.ctrl_transfer(VENDOR_IN, CALIBRATION, 1, 1, 8)) == bytes(8)  # dead cell
    with pytest.raises(usb.core.USBError) as stalled:
        dev.ctrl_transfer(VENDOR_IN, 0x42, 0, 0, 8)
    assert stalled.value.errno == errno.EPIPE


def test_coefficients_are_realistic_and_differ_between_boards() -> None:
    args = {"seed": 3, "fed_rows": (0,), "ambient_kpa": 101.3, "noise_counts": 0.0}
    alive = [(0, c) for c in range(6)]
    a = SensorBank(alive=alive, serial="A1", temperature_noise_counts=0.0, **args)  # type: ignore[arg-type]
    b = SensorBank(alive=alive, serial="B2", temperature_noise_counts=0.0, **args)  # type: ignore[arg-type]
    again = SensorBank(alive=alive, serial="A1", temperature_noise_counts=0.0, **args)  # type: ignore[arg-type]
    assert not np.array_equal(a.coefficients.a0, b.coefficients.a0)
    assert np.array_equal(a.coefficients.a0, again.coefficients.a0)
    assert np.all(np.abs(a.coefficients.a0 - 2000) < 300)
    assert np.all(np.abs(a.coefficients.b1 + 2.4) < 0.4)
    assert np.all(np.abs(a.coefficients.c12 - 8e-4) < 2e-4)


def test_sensor_noise_and_the_modulo_1024_wrap() -> None:
    alive = [(0, c) for c in range(6)]
    bank = SensorBank(
        alive=alive,
        serial="A1",
        seed=0,
        fed_rows=(0,),
        ambient_kpa=101.3,
        noise_counts=1.0,
        temperature_noise_counts=0.0,
    )
    sample = PressureSample(0, (101.3, 101.3, 101.3, 101.3, 101.3, 175.0), 25.0)
    padc = np.array([mpl115a2.decode_frame(bank.frame(sample))[0] for _ in range(400)])
    assert 0.8 < float(np.std(padc[:, 0])) < 1.2  # about one count of noise
    tadc = np.full(6, 498)
    exact = mpl115a2.padc_for_pressure(sample.pressures_kpa, tadc, bank.coefficients)
    assert exact[5] < 0  # 175 kPa is beyond the chip's 10 bits: it wraps
    assert abs(float(np.median(padc[:, 5])) - (exact[5] % 1024)) < 1.0


def test_timer_sets_the_frame_period(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1"))
    (dev,) = find(backend)
    board = backend.board()
    start(dev, 1070)
    assert board.streaming
    assert board.period_ns == 1070 * 8_000 + 12 * 120_000  # 10 ms: 100 Hz
    assert len(dev.read(0x81, 720, 200)) == 48  # 4 bytes per alive sensor
    assert list(dev.ctrl_transfer(VENDOR_IN, TIMER, 0, 0, 1)) == [0]
    assert not board.streaming and board.queued_frames == 0
    with pytest.raises(usb.core.USBTimeoutError):
        dev.read(0x81, 720, 30)


def test_the_board_holds_one_frame_and_loses_the_rest_while_the_host_does_not_read(
    make_backend: MakeBackend,
) -> None:
    source = ScriptedSource(lambda k: (101.3,) * 6)
    backend = make_backend(BoardConfig(serial="A1", noise_counts=0), source)
    (dev,) = find(backend)
    board = backend.board()
    start(dev, 1070)  # 10 ms per frame
    time.sleep(0.2)  # 20 periods without a read: the behaviour under test
    assert (board.queued_frames, board.frames_produced, source.calls) == (1, 1, 1)
    taken = time.monotonic_ns()
    dev.read(0x81, 720, 100)  # the frame from 190 ms ago ...
    dev.read(0x81, 720, 100)  # ... and the next, converted when that one was taken
    truth = board.frame_truth()
    first, second, *later = truth  # a test starved for a period finds a third made since ...
    assert len(later) <= 1 and all(t.taken_ns < 0 for t in later)  # ... held, not lost
    assert first.ready_ns < taken - 150_000_000
    assert second.sample_ns == first.taken_ns >= taken
    assert second.ready_ns - second.sample_ns == board.period_ns  # one period after its conversion


def test_write_only_vendor_requests_are_acted_on(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1"))
    (dev,) = find(backend)
    dev.ctrl_transfer(0x40, TIMER, 1070, 0xFF, b"")  # host-to-device: the firmware starts anyway
    assert backend.board().streaming
    assert len(dev.read(0x81, 720, 200)) == 48
    dev.ctrl_transfer(0x40, TIMER, 0, 0, b"")
    assert not backend.board().streaming
    backend = make_backend(BoardConfig(serial="B2", vendor_out_acts=False))
    (dev,) = find(backend)
    dev.ctrl_transfer(0x40, TIMER, 1070, 0xFF, b"")
    assert not backend.board().streaming


def test_a_compare_value_above_the_timer_top_never_fires(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1"))
    (dev,) = find(backend)
    start(dev, 40_000)  # 0.32 s asked for; the counter wraps at 32768 before reaching it
    with pytest.raises(usb.core.USBTimeoutError):
        dev.read(0x81, 720, 500)
    assert backend.board().frames_produced == 0
    backend = make_backend(BoardConfig(serial="B2", timer_top=None))
    (dev,) = find(backend)
    start(dev, 40_000)
    assert len(dev.read(0x81, 720, 700)) == 48


def test_a_nacking_sensor_hangs_the_stream_until_a_power_cycle(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1", failed_sensors=((0, 3),)))
    (dev,) = find(backend)
    board = backend.board()
    start(dev, 1070)
    with pytest.raises(usb.core.USBTimeoutError):
        dev.read(0x81, 720, 150)
    assert board.hung and board.frames_produced == 0
    # Control requests are still answered: a rescan no longer finds the sensor, but a new
    # START does not free the read loop.
    assert list(dev.ctrl_transfer(VENDOR_IN, SCAN, 0, 0, 8))[:2] == [0x37, 0x3F]
    start(dev, 1070)
    with pytest.raises(usb.core.USBTimeoutError):
        dev.read(0x81, 720, 150)
    backend.unplug()
    backend.replug()
    (dev,) = find(backend)
    start(dev, 1070)
    assert len(dev.read(0x81, 720, 200)) == 44  # 11 sensors: the power-up scan left it out
    assert not board.hung


def test_a_failed_sensor_sends_zeros_on_the_older_firmware(make_backend: MakeBackend) -> None:
    config = BoardConfig(serial="A1", failed_sensors=((0, 3),), failed_sensor_hangs=False)
    backend = make_backend(config)
    (dev,) = find(backend)
    start(dev, 1070)
    frame = bytes(dev.read(0x81, 720, 200))
    assert len(frame) == 48 and frame[12:16] == bytes(4) and any(frame[:12])
    backend.board().fail_sensor(0, 4)
    dev.read(0x81, 720, 200)  # converted before the failure
    assert bytes(dev.read(0x81, 720, 200))[16:20] == bytes(4)


def test_the_queued_pipe_of_a_kinder_firmware_stops_production_until_the_host_reads(
    make_backend: MakeBackend,
) -> None:
    seen: list[int] = []
    source = ScriptedSource(lambda k: seen.append(k) or (101.3,) * 6)  # type: ignore[func-returns-value]
    backend = make_backend(BoardConfig(serial="A1", noise_counts=0, hold_one_frame=False), source)
    (dev,) = find(backend)
    board = backend.board()
    start(dev, 1)  # as fast as the sensors allow: ~1.45 ms per frame
    wait_until(lambda: board.queued_frames == 8, what="8 frames queued")  # 8 x 64-byte buffers
    wait_until(lambda: source.calls == 9, what="a ninth frame read out")  # waiting for room
    time.sleep(0.05)  # ~35 frame periods more without a read: the behaviour under test
    assert (board.queued_frames, board.frames_produced, source.calls) == (8, 8, 9)
    dev.read(0x81, 720, 100)
    wait_until(lambda: board.frames_produced == 9, what="the waiting frame queued")
    assert board.frames_produced == 9


def test_frames_longer_than_the_read_buffer(make_backend: MakeBackend) -> None:
    config = BoardConfig(serial="A1", alive_map=(0x3F, 0x3F, 0x3F, 0, 0, 0, 0, 0))
    backend = make_backend(config)
    (dev,) = find(backend)
    start(dev, 1)
    assert packets(bytes(72)) == 2 and packets(bytes(64)) == 2 and packets(bytes(48)) == 1
    wait_until(
        lambda: backend.board().queued_frames == 1, what="a frame"
    )  # one 72-byte frame, 2 buffers, held
    time.sleep(0.01)  # ~7 frame periods more: still the one, held
    assert backend.board().queued_frames == 1
    assert len(dev.read(0x81, 64, 100)) == 64  # a full buffer ends the transfer ...
    assert len(dev.read(0x81, 64, 100)) == 8  # ... the rest comes with the next read
    with pytest.raises(usb.core.USBError) as overflow:
        dev.read(0x81, 50, 100)
    assert overflow.value.errno == errno.EOVERFLOW


def test_unplug_and_replug(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1"))
    (dev,) = find(backend)
    start(dev, 1070)
    errors: list[BaseException] = []
    frames: list[int] = []

    def blocked_reader() -> None:
        try:
            while True:
                frames.append(len(dev.read(0x81, 720, 5000)))
        except usb.core.USBError as exc:
            errors.append(exc)

    reader = threading.Thread(target=blocked_reader, daemon=True)
    reader.start()
    wait_until(lambda: frames, what="the reader streaming")  # then back in a blocking read
    backend.unplug()
    reader.join(timeout=1.0)
    assert not reader.is_alive(), "an unplug must wake a blocked read"
    assert isinstance(errors[0], usb.core.USBError) and errors[0].errno == errno.ENODEV
    assert "No such device" in str(errors[0])
    assert find(backend) == []
    with pytest.raises(usb.core.USBError) as gone:
        dev.ctrl_transfer(VENDOR_IN, SCAN, 0, 0, 8)
    assert gone.value.errno == errno.ENODEV
    old_address = dev.address
    backend.replug()
    (again,) = find(backend)
    assert again.address != old_address and again.serial_number == "A1"
    assert not backend.board().streaming  # power-up state
    with pytest.raises(usb.core.USBError):  # the old handle stays dead, as with libusb
        dev.ctrl_transfer(VENDOR_IN, SCAN, 0, 0, 8)
    assert len(again.ctrl_transfer(VENDOR_IN, SCAN, 0, 0, 8)) == 8


def test_stall_pauses_production(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1"))
    (dev,) = find(backend)
    start(dev, 100)
    dev.read(0x81, 720, 100)
    backend.stall(0.3)
    produced = backend.board().frames_produced
    time.sleep(0.1)
    assert backend.board().frames_produced <= produced + 1  # at most one in flight
    assert len(dev.read(0x81, 720, 1000)) == 48  # resumes after the stall


class _FlakySource:
    def __init__(self) -> None:
        self.calls = 0

    def latest(self) -> PressureSample:
        self.calls += 1
        if self.calls % 2 == 0:
            raise ConnectionError("the world went away")
        if self.calls == 3:
            return PressureSample(0, (101.3,) * 5, 25.0)  # malformed: 5 taxels
        return PressureSample(0, (120.0,) * 6, 25.0)


def test_a_failing_source_does_not_stop_the_board(
    make_backend: MakeBackend, caplog: pytest.LogCaptureFixture
) -> None:
    source = _FlakySource()
    backend = make_backend(BoardConfig(serial="A1", noise_counts=0.0), source)
    (dev,) = find(backend)
    start(dev, 1)
    coefficients = backend.board().bank.coefficients
    for _ in range(6):
        padc, tadc = mpl115a2.decode_frame(bytes(dev.read(0x81, 720, 200)))
        assert mpl115a2.pressure_kpa(padc, tadc, coefficients)[0] == pytest.approx(120.0, abs=0.1)
    assert source.calls >= 6
    assert caplog.text.count("pressure source failed") >= 1


def test_faults_permission_and_kernel_driver(make_backend: MakeBackend) -> None:
    backend = make_backend(BoardConfig(serial="A1", permission_denied=True))
    (dev,) = find(backend)  # enumerating needs no access ...
    with pytest.raises(ValueError, match="no langid"):  # ... reading strings does
        _ = dev.serial_number
    backend = make_backend(BoardConfig(serial="A1", kernel_driver_active=True))
    (dev,) = find(backend)
    assert dev.is_kernel_driver_active(0)
    with pytest.raises(usb.core.USBError) as busy:
        usb.util.claim_interface(dev, 0)
    assert busy.value.errno == errno.EBUSY
    dev.detach_kernel_driver(0)
    usb.util.claim_interface(dev, 0)


def test_coefficient_buffer_bug_reproduces_the_5_column_layout(make_backend: MakeBackend) -> None:
    alive_map = (0x3F, 0x3F, 0, 0, 0, 0, 0x3F, 0)
    backend = make_backend(BoardConfig(serial="A1", alive_map=alive_map))  # the firmware's default
    (dev,) = find(backend)
    bank = backend.board().bank

    def get(row: int, column: int) -> bytes:
        return bytes(dev.ctrl_transfer(VENDOR_IN, CALIBRATION, column, row, 8))

    def own(row: int, column: int) -> bytes:
        return bytes(bank.coefficient_bytes[bank.alive.index((row, column))])

    assert get(0, 4) == own(0, 4)
    assert get(0, 5) == own(1, 0)  # offset 40 is row 1 column 0's
    assert get(6, 1) == own(6, 1)  # offset 248: the last one that fits
    assert get(0, 0) == own(6, 2)  # offset 256 wraps to 0


def test_board_config_validation() -> None:
    with pytest.raises(SimConfigError, match="alive_map must be 8 bitmasks"):
        BoardConfig(alive_map=(0x40,) * 8)
    with pytest.raises(SimConfigError, match=r"failed_sensors \[\(2, 0\)\] are not alive"):
        BoardConfig(failed_sensors=((2, 0),))
    with pytest.raises(SimConfigError, match="serial must be"):
        BoardConfig(serial="bad\x00")
    with pytest.raises(SimConfigError, match="timer_top"):
        BoardConfig(timer_top=0)
    with pytest.raises(ValueError, match="6 taxels"):
        ConstantSource((101.0,) * 5)


def _feed_server(packet: bytes) -> tuple[socket.socket, threading.Thread, threading.Event]:
    """A stand-in for the rig's feed port: sends one packet, then sets the event when the client
    hangs up."""
    server = socket.create_server(("127.0.0.1", 0))
    hung_up = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            conn.settimeout(5.0)
            conn.sendall(packet)
            if conn.recv(1) == b"":
                hung_up.set()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return server, thread, hung_up


def _world(taxels: tuple[float, ...], temperature_c: float) -> WorldState:
    return WorldState(
        time_s=1.0,
        pressure_kpa=taxels,
        temperature_c=temperature_c,
        tcp_pose=(0.0,) * 6,
        tcp_twist=(0.0,) * 6,
        contact_wrench=(0.0,) * 6,
        normal_force_n=2.5,
        contact_point=(0.0,) * 3,
        in_contact=True,
        slipping_translational=False,
        slipping_rotational=False,
    )


class _StubFeed:
    def __init__(self, sample: WorldSample | None) -> None:
        self.sample = sample

    def latest(self) -> WorldSample | None:
        return self.sample


def test_feed_source_maps_world_samples() -> None:
    taxels = (101.3, 110.0, 120.0, 130.0, 105.0, 101.3)
    stub = _StubFeed(None)
    source = FeedSource(stub)
    assert source.latest() is None
    stub.sample = decode(encode(7, 123, 1.0, _world(taxels, 31.0)))
    assert source.latest() == PressureSample(123, taxels, 31.0)


def test_board_fed_by_a_real_feed_client(make_backend: MakeBackend) -> None:
    taxels = (101.3, 110.0, 120.0, 130.0, 105.0, 101.3)
    server, thread, hung_up = _feed_server(encode(1, 123, 1.0, _world(taxels, 31.0)))
    try:
        port = server.getsockname()[1]
        backend = EmulatedTakkTileBackend.from_feed("127.0.0.1", port, BoardConfig(noise_counts=0.0))
        try:
            (dev,) = find(backend)
            start(dev, 100)
            deadline = time.monotonic() + 2.0
            kpa = np.zeros(12)
            while abs(kpa[1] - 110.0) > 0.1 and time.monotonic() < deadline:  # ambient until fed
                padc, tadc = mpl115a2.decode_frame(bytes(dev.read(0x81, 720, 200)))
                kpa = mpl115a2.pressure_kpa(padc, tadc, backend.board().bank.coefficients)
        finally:
            backend.close()
        assert hung_up.wait(2.0), "closing the backend must close its feed client"
    finally:
        server.close()
        thread.join(timeout=2.0)
    assert np.allclose(kpa[:6], taxels, atol=0.1)
    assert np.allclose(kpa[6:], 101.325, atol=0.2)  # row 1 is not in contact
    assert np.allclose(mpl115a2.temperature_c(tadc), 31.0, atol=0.4)
