"""TakkTileDriver over the real pyusb API, with the emulated board plugged in below it."""

from __future__ import annotations

import logging
import re
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from recorder import mpl115a2
from recorder.errors import (
    DeviceLostError,
    DeviceNotFoundError,
    DevicePermissionError,
    DeviceProtocolError,
    DeviceTimeoutError,
    FrameLengthError,
    RecorderConfigError,
    RecorderError,
)
from recorder.sources import Source
from recorder.takktile import TakkTileConfig, TakkTileDriver, find_boards
from recorder.takktile_frames import FrameDecoder, RawFrame, TakkTileCalibrator
from schemas.metadata import Calibration, RigInfo
from sim.takktile_board import EmulatedTakkTileBackend
from sim.takktile_firmware import BoardConfig
from sim.takktile_sources import ConstantSource, PressureSample, PressureSource, ScriptedSource
from tests.wait import wait_until

MakeBackend = Callable[..., EmulatedTakkTileBackend]
TAXELS = (101.3, 96.0, 110.0, 121.5, 133.0, 140.0)


class CounterSource:
    """Numbers the frames: frame k carries k in taxels 0 and 1 (1 kPa per step, base 64)."""

    def __init__(self) -> None:
        self.stamps_ns: list[int] = []  # when frame k was sampled

    def latest(self) -> PressureSample:
        k = len(self.stamps_ns)
        self.stamps_ns.append(time.monotonic_ns())
        return PressureSample(
            self.stamps_ns[-1], (60.0 + k % 64, 60.0 + k // 64 % 64, 101.3, 101.3, 101.3, 101.3), 25.0
        )

    @staticmethod
    def number(kpa: np.ndarray) -> int:
        return round(float(kpa[0]) - 60) + 64 * round(float(kpa[1]) - 60)


@pytest.fixture
def make_backend() -> Iterator[MakeBackend]:
    made: list[EmulatedTakkTileBackend] = []

    def make(
        config: BoardConfig | None = None, source: PressureSource | None = None
    ) -> EmulatedTakkTileBackend:
        backend = EmulatedTakkTileBackend(config or BoardConfig(serial="A1"), source)
        made.append(backend)
        return backend

    yield make
    for backend in made:
        backend.close()


@pytest.fixture
def drivers() -> Iterator[list[TakkTileDriver]]:
    """Drivers to close after the test, even when it fails."""
    opened: list[TakkTileDriver] = []
    yield opened
    for driver in opened:
        driver.close()


def open_driver(
    backend: EmulatedTakkTileBackend, drivers: list[TakkTileDriver], **config: object
) -> TakkTileDriver:
    driver = TakkTileDriver(TakkTileConfig(**config), backend=backend)  # type: ignore[arg-type]
    drivers.append(driver)
    driver.connect()
    return driver


def test_picks_a_board_by_serial_or_by_index(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    backend = make_backend(BoardConfig(serial="B2"))
    backend.add_board(BoardConfig(serial="A1", alive_map=(0x3F, 0, 0, 0, 0, 0, 0, 0)))
    assert [s for s, _ in find_boards(backend)] == ["A1", "B2"]
    by_index = open_driver(backend, drivers, index=1)
    assert by_index.info.serial == "B2"
    by_serial = open_driver(backend, drivers, serial="A1")
    assert by_serial.info.serial == "A1"
    assert by_serial.info.alive == tuple((0, c) for c in range(6))
    with pytest.raises(
        DeviceNotFoundError, match="No TakkTile board with serial 'C3': connected boards are A1, B2"
    ):
        open_driver(backend, drivers, serial="C3")
    with pytest.raises(DeviceNotFoundError, match="board index 2"):
        open_driver(backend, drivers, index=2)


def test_connect_reads_identity_alive_map_and_coefficients(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    backend = make_backend(BoardConfig(serial="A1", firmware_version="v2-7439576"))
    driver = TakkTileDriver(TakkTileConfig(), backend=backend)
    assert not driver.connected and not backend.board().streaming  # the constructor did no I/O
    drivers.append(driver)
    with driver:
        info = driver.info
        assert (info.serial, info.hardware_version, info.firmware_version) == ("A1", "1.0", "v2-7439576")
        assert info.alive_map == (0x3F, 0x3F, 0, 0, 0, 0, 0, 0)
        assert info.row_indices(1) == (6, 7, 8, 9, 10, 11)
        assert info.timer_value == 1070 and info.frame_rate_hz == pytest.approx(100.0)
        rig = RigInfo(**info.rig_fields())
        assert (rig.takktile_serial, rig.takktile_firmware, rig.alive) == (
            "A1",
            "v2-7439576",
            list(info.alive),
        )
        board = backend.board()
        assert board.streaming and board.period_ns == 10_000_000
        # Every sensor's own coefficients but (0, 5)'s: the firmware's buffer slot 40 holds
        # (1, 0)'s, and the driver says so in the calibration record.
        own = [i for i, rc in enumerate(info.alive) if rc != (0, 5)]
        assert np.array_equal(driver.calibrator.coefficients.a0[own], board.bank.coefficients.a0[own])
        assert np.array_equal(driver.calibrator.coefficients.c12[own], board.bank.coefficients.c12[own])
        assert info.coefficient_overflow == (((0, 5), (1, 0)),)
        got = {(b.row, b.column): b.coefficients_of for b in driver.calibration().barometers}
        assert got[(0, 5)] == (1, 0) and sum(v is not None for v in got.values()) == 1
        assert info.sample_delay_ns == 1070 * 8_000 + 12 * 120_000  # a whole period here
        assert isinstance(driver, Source)
    assert not driver.connected and not backend.board().streaming  # close() stopped sampling
    driver.close()  # idempotent
    with pytest.raises(RecorderError, match="not connected"):
        driver.read_frame()


def test_decoded_kpa_matches_the_source(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    # Each sensor's own coefficients (the firmware's buffer overflow has its own test).
    exact = make_backend(
        BoardConfig(
            serial="A1", noise_counts=0.0, temperature_noise_counts=0.0, coefficient_buffer_bug=False
        ),
        ConstantSource(TAXELS, temperature_c=30.0),
    )
    driver = open_driver(exact, drivers)
    kpa, deg_c = driver.compensate(driver.read_frame())
    assert np.abs(kpa[:6] - TAXELS).max() < 0.1  # Padc quantisation: ~0.13 kPa per count
    assert np.abs(kpa[6:] - 101.325).max() < 0.1  # the second fingertip reads the atmosphere
    assert np.abs(deg_c - 30.0).max() < 0.1

    noisy = make_backend(BoardConfig(serial="N1", coefficient_buffer_bug=False), ConstantSource(TAXELS))
    driver = open_driver(noisy, drivers)
    frames = [driver.read_frame() for _ in range(30)]
    kpa = np.stack([driver.compensate(f)[0] for f in frames])
    assert np.abs(kpa[:, :6] - TAXELS).max() < 0.7  # one count of noise, single frames
    assert np.abs(np.median(kpa[:, :6], axis=0) - TAXELS).max() < 0.2


def test_streams_at_the_set_rate(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend()
    for rate_hz, n in ((100.0, 60), (400.0, 200)):
        driver = open_driver(backend, drivers, rate_hz=rate_hz)
        assert backend.board().period_ns == pytest.approx(1e9 / rate_hz, rel=0.01)
        stamps = np.array([driver.read_frame().receive_ns for _ in range(n)])
        # The board converts the next frame once the host took the last: a frame that waited in
        # the pipe for a starved host (the emulator knows how long) delays the ones after it.
        taken = [t for t in backend.board().frame_truth() if t.taken_ns >= 0][-n:]
        waited = np.array([t.taken_ns - t.ready_ns for t in taken])
        # Median interval: robust to a scheduling hiccup between a take and its stamp.
        intervals = np.diff(stamps) - waited[1:]
        assert float(np.median(intervals)) == pytest.approx(1e9 / rate_hz, rel=0.05), intervals
        driver.close()


def test_tight_loop_gets_every_frame_once_and_starts_fresh(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    source = CounterSource()
    backend = make_backend(BoardConfig(serial="A1", noise_counts=0.0), source)
    driver = open_driver(backend, drivers, rate_hz=200)
    time.sleep(0.15)  # the host is busy elsewhere: the board holds one old frame, makes no more
    before_ns = time.monotonic_ns()
    frames = [driver.read_frame() for _ in range(80)]
    numbers = [CounterSource.number(driver.compensate(f)[0]) for f in frames]
    assert numbers[0] == 1  # the initial drain discarded the one that waited ...
    assert source.stamps_ns[numbers[0]] > before_ns  # ... so the first one was sampled after
    assert np.all(np.diff(numbers) == 1), "a tight loop must see each frame exactly once"


def test_slow_reader_receives_old_frames(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    source = CounterSource()
    backend = make_backend(BoardConfig(serial="A1", noise_counts=0.0), source)
    driver = open_driver(backend, drivers, rate_hz=200, drain_on_start=False)
    numbers: list[int] = []
    ages_ns: list[int] = []
    for _ in range(3):
        time.sleep(0.1)  # 20 frame periods between reads
        frame = driver.read_frame()
        k = CounterSource.number(driver.compensate(frame)[0])
        numbers.append(k)
        ages_ns.append(frame.receive_ns - source.stamps_ns[k])
    assert numbers == [0, 1, 2]  # the board made no frame while it waited: none lost in a queue
    assert min(ages_ns) > 50_000_000  # ... each sampled long before it was read
    time.sleep(0.02)
    assert driver.drain() == 1  # the one waiting
    fresh = driver.read_frame()
    k = CounterSource.number(driver.compensate(fresh)[0])
    assert fresh.receive_ns - source.stamps_ns[k] < 50_000_000


def test_stamps_are_sample_times_across_host_stalls(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    """Frame time = when the barometers sampled (the emulator's ground truth), whether the host
    read at once or 50 ms late; a stall is a gap, never a burst of near-equal stamps."""
    source = CounterSource()
    backend = make_backend(BoardConfig(serial="A1", noise_counts=0.0), source)
    driver = open_driver(backend, drivers)
    frames = []
    for k in range(120):
        if k % 30 == 29:
            time.sleep(0.05)  # the host is away: the board holds one frame and makes no more
        frames.append(driver.read_frame())
    truth = {t.number: t for t in backend.board().frame_truth()}
    numbers = [CounterSource.number(driver.compensate(f)[0]) for f in frames]
    assert np.diff(numbers).tolist() == [1] * 119  # no frame made is lost on the way
    true_ns = np.array([truth[k].sample_ns for k in numbers])
    error_ms = (np.array([f.sample_ns for f in frames]) - true_ns) / 1e6
    receive_error_ms = (np.array([f.receive_ns for f in frames]) - true_ns) / 1e6
    # A conversion starts when the host takes the previous frame; the host can only stamp that
    # take after the read returns. So a stamp is late by the host's delay in stamping the last
    # take (which a loaded machine stretches, and the emulator knows), or by what the previous
    # stamp was late (the timer-period floor carries it): never more, and never early.
    stamping_ms = np.array(
        [(f.receive_ns - truth[k].taken_ns) / 1e6 for f, k in zip(frames, numbers, strict=True)]
    )
    allowed_ms = np.maximum(stamping_ms[:-1], error_ms[:-1]) + 0.001
    assert (error_ms >= 0).all(), error_ms
    assert (error_ms[1:] <= allowed_ms).all(), np.stack([error_ms[1:], allowed_ms])
    assert float(np.median(receive_error_ms)) > 9.0  # uncorrected: a whole period late
    stamps = np.array([f.sample_ns for f in frames])
    steps_ms = np.diff(stamps) / 1e6
    assert steps_ms.min() > 8.0  # never two stamps closer than the timer period
    # Each stall: a gap of ~5 periods the board never sampled (a starved test thread can add
    # more, to the truth as to the stamps).
    stalls = [29, 59, 89]
    assert (steps_ms[stalls] > 45).all(), steps_ms[stalls]


def test_a_hung_read_loop_is_device_loss(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend()
    driver = open_driver(backend, drivers, silence_ms=150)
    driver.read_frame()
    backend.board().fail_sensor(0, 3)  # NACKs from now on: the firmware hangs reading it
    deadline = time.monotonic() + 2.0
    lost: DeviceLostError | None = None
    while lost is None and time.monotonic() < deadline:
        try:
            driver.read(20)  # a frame or two already converted, then None, then lost
        except DeviceLostError as exc:
            lost = exc
    assert lost is not None and re.search(r"sent no frame for 0\.1[5-9] s while streaming", str(lost))
    with pytest.raises(DeviceLostError, match=r"other sensors alive \(missing \[\(0, 3\)\]\)"):
        driver.reconnect()  # the rescan no longer sees the sensor: not the trial's channels
    assert not driver.connected
    backend.board().stall(5.0)
    backend.unplug()
    backend.replug()  # power cycle: the read loop is free, the sensor is still dead
    with pytest.raises(DeviceLostError, match="other sensors alive"):
        driver.reconnect()


def test_a_board_that_answers_but_streams_nothing_stays_lost(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    backend = make_backend()
    driver = open_driver(backend, drivers, silence_ms=100)
    driver.read_frame()
    backend.stall(3.0)  # the I2C bus is held: control requests work, frames do not come
    with pytest.raises(DeviceLostError, match="answers but sends no frames"):
        driver.reconnect()
    assert not driver.connected and driver.reconnects == 0


def test_slow_rates_the_timer_cannot_make_are_refused(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    backend = make_backend()
    with pytest.raises(
        RecorderConfigError,
        match=r"rate_hz 2 is out of reach with 12 alive sensors: the board's timer makes 3\.79 to 691 Hz "
        r"\(its counter wraps at 32768 ticks",
    ):
        open_driver(backend, drivers, rate_hz=2)
    assert not backend.board().streaming
    driver = open_driver(backend, drivers, rate_hz=5)  # slow, but the timer fires
    frame = driver.read_frame()  # the default timeout covers two periods (400 ms)
    taken = [t for t in backend.board().frame_truth() if t.taken_ns >= 0][-1]
    assert taken.ready_ns - taken.sample_ns == pytest.approx(0.2e9, rel=0.02)  # a 5 Hz frame
    # stamped a period before it was received: late only by however late the host took it
    assert 0 <= frame.sample_ns - taken.sample_ns <= max(0, frame.receive_ns - taken.ready_ns) + 4_000_000


def test_timeouts(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend()
    driver = open_driver(backend, drivers)
    driver.read_frame()
    backend.stall(0.4)
    driver.read(30)  # at most one frame was in flight when the stall began
    with pytest.raises(DeviceTimeoutError, match="No frame from TakkTile board A1 within 30 ms"):
        driver.read_frame(timeout_ms=30)
    assert driver.read(30) is None  # the Source-protocol read reports a timeout as None
    assert driver.read_frame(timeout_ms=1000).pressure_adc.shape == (12,)  # and resumes


def test_unplug_raises_lost_and_reconnect_recovers(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    backend = make_backend()
    driver = open_driver(backend, drivers)
    driver.tare(n_frames=5)
    tare_kpa = driver.calibrator.tare.zero_kpa.copy()
    errors: list[BaseException] = []
    frames: list[RawFrame] = []

    def reader() -> None:
        try:
            while True:
                frames.append(driver.read_frame(timeout_ms=5000))
        except RecorderError as exc:
            errors.append(exc)

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    wait_until(lambda: frames, what="the reader streaming")  # then back in a blocking read
    backend.unplug()
    thread.join(timeout=1.0)
    assert not thread.is_alive(), "an unplug must end a blocked read at once"
    assert isinstance(errors[0], DeviceLostError) and isinstance(errors[0], ConnectionError)
    assert "No such device (it may have been disconnected) (errno 19)" in str(errors[0])
    with pytest.raises(DeviceNotFoundError, match=r"No TakkTile board \(USB 59e3:74c7\) found"):
        driver.reconnect()
    backend.replug()
    driver.reconnect()
    assert driver.reconnects == 1 and backend.board().streaming
    assert driver.read_frame().pressure_adc.shape == (12,)
    assert np.array_equal(driver.calibrator.tare.zero_kpa, tare_kpa)  # same sensors: tare kept


def test_no_board_and_no_permission(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend()
    backend.unplug()
    with pytest.raises(DeviceNotFoundError) as missing:
        open_driver(backend, drivers)
    message = str(missing.value)
    assert 'ATTR{idVendor}=="59e3", ATTR{idProduct}=="74c7", MODE="0666"' in message
    assert "lsusb" in message
    denied = make_backend(BoardConfig(serial="A1", permission_denied=True))
    with pytest.raises(DevicePermissionError, match=r"opening it was denied\. .*udev rule"):
        open_driver(denied, drivers)
    with pytest.raises(DeviceNotFoundError, match="TakkTile"):
        find_boards(None)  # the system's libusb: no backend here, or no board plugged in


def test_board_without_sensors_is_refused(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend(BoardConfig(serial="A1", alive_map=(0,) * 8, fed_rows=()))
    with pytest.raises(DeviceProtocolError, match=r"sees no sensors .* check the fingertip's cable"):
        open_driver(backend, drivers)
    assert not backend.board().streaming


def test_detaches_an_active_kernel_driver(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend(BoardConfig(serial="A1", kernel_driver_active=True))
    open_driver(backend, drivers)
    assert not backend.board().kernel_driver_active


def test_wrong_frame_length(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    odd = make_backend(BoardConfig(serial="A1", frame_extra_bytes=2))
    driver = open_driver(odd, drivers)
    with pytest.raises(FrameLengthError, match="sent a 50-byte frame but its 12 alive sensors need 48 bytes"):
        driver.read_frame()
    # Zero chunks beside exactly the alive sensors' data: old firmware's dead cells, dropped.
    legacy = make_backend(
        BoardConfig(serial="L1", frame_extra_bytes=4, noise_counts=0.0, coefficient_buffer_bug=False),
        ConstantSource(TAXELS),
    )
    driver = open_driver(legacy, drivers)
    kpa, _ = driver.compensate(driver.read_frame())
    assert np.abs(kpa[:6] - TAXELS).max() < 0.1


def test_failed_sensor_reads_are_nan(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    # Older firmware sent four zero bytes for a failed read (today's hangs: see above).
    backend = make_backend(BoardConfig(serial="A1", failed_sensors=((1, 3),), failed_sensor_hangs=False))
    driver = open_driver(backend, drivers)
    frame = driver.read_frame()
    assert frame.valid.tolist() == [True] * 9 + [False] + [True] * 2
    kpa, deg_c = driver.compensate(frame)
    assert np.isnan(kpa[9]) and np.isnan(deg_c[9]) and not np.isnan(kpa[:9]).any()
    tare = driver.tare(n_frames=3)
    assert np.isnan(tare.zero_kpa[9]) and not np.isnan(tare.zero_kpa[:9]).any()
    calibrated = driver.calibrate(driver.read_frame())
    assert np.isnan(calibrated.pressure_zeroed_kpa[9])
    assert np.abs(calibrated.pressure_zeroed_kpa[:9]).max() < 0.7


def test_tare_and_calibration_record(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    backend = make_backend(BoardConfig(serial="A1", coefficient_buffer_bug=False), ConstantSource(TAXELS))
    driver = open_driver(backend, drivers)
    assert not driver.calibrator.tared
    tare = driver.tare(n_frames=20)
    assert driver.calibrator.tared and tare.frames == 20
    assert np.abs(tare.zero_kpa[:6] - TAXELS).max() < 0.2
    calibrated = driver.calibrate(driver.read_frame())
    assert np.abs(calibrated.pressure_zeroed_kpa).max() < 0.7
    assert np.abs(calibrated.pressure_zeroed_counts).max() <= 4
    record = driver.calibration()
    assert [(b.row, b.column) for b in record.barometers] == list(driver.info.alive)
    noise = [b.zero_noise_counts for b in record.barometers]  # the board's 1 count rms of Padc noise
    assert all(n is not None and 0.5 < n < 1.6 for n in noise), noise
    assert record.barometers[3].zero_adc == int(tare.zero_adc[3])
    restored = TakkTileCalibrator.from_metadata(Calibration.from_record(record.to_record()))
    frame = driver.read_frame()
    assert np.allclose(
        restored.calibrate(frame).pressure_zeroed_kpa, driver.calibrate(frame).pressure_zeroed_kpa
    )


def test_unwrap_follows_pressure_through_the_10_bit_wrap(
    make_backend: MakeBackend, drivers: list[TakkTileDriver]
) -> None:
    def ramp(k: int) -> tuple[float, ...]:
        return (min(100.0 + 1.0 * k, 175.0),) + (101.3,) * 5  # into the wrap and beyond

    def run(**config: object) -> tuple[np.ndarray, np.ndarray]:
        source = ScriptedSource(ramp)
        backend = make_backend(BoardConfig(serial=f"W{len(drivers)}", noise_counts=0.0), source)
        driver = open_driver(backend, drivers, rate_hz=400, drain_on_start=False, **config)
        frames = [driver.read_frame() for _ in range(90)]
        truth = np.array([ramp(k)[0] for k in range(90)])
        return np.array([driver.compensate(f)[0][0] for f in frames]), truth

    wrapped, truth = run()
    assert np.abs(wrapped - truth).max() > 50  # without unwrapping the pressure jumps
    unwrapped, truth = run(unwrap=True)
    assert np.abs(unwrapped - truth).max() < 0.1


def test_legacy_fold_applies_to_zeroed_counts_only() -> None:
    decoder = FrameDecoder(2)
    coefficients = mpl115a2.Coefficients.of(a0=[2000.0, 2000.0], b1=[-2.4] * 2, b2=[-0.9] * 2, c12=[8e-4] * 2)
    calibrator = TakkTileCalibrator([(0, 0), (0, 1)], coefficients, legacy_fold=True)
    frame = decoder.from_counts(0, [300, 700], [498, 498])
    assert calibrator.counts(frame).tolist() == [300.0, 324.0]
    kpa, _ = calibrator.compensate(frame)
    assert kpa[1] == pytest.approx(mpl115a2.pressure_kpa(700, 498, coefficients.take([1]))[0])


def test_coefficient_buffer_bug_is_flagged(
    make_backend: MakeBackend, drivers: list[TakkTileDriver], caplog: pytest.LogCaptureFixture
) -> None:
    alive_map = (0x3F, 0x3F, 0, 0, 0, 0, 0x3F, 0x3F)  # an 8-row board: rows 6-7 wrap around
    backend = make_backend(BoardConfig(serial="A1", alive_map=alive_map))
    with caplog.at_level(logging.INFO, logger="recorder.takktile"):
        driver = open_driver(backend, drivers)
    overflow = dict(driver.info.coefficient_overflow)
    assert overflow[(0, 0)] == (6, 2)  # slot (40*6 + 8*2) & 0xFF = 0
    assert overflow[(0, 5)] == overflow[(1, 0)] == (7, 2)  # slot 40: (1, 0), then (7, 2) wrote it
    assert overflow[(6, 5)] == (7, 0)  # slot 24, last written by (7, 0)
    assert len(overflow) == 11 and not {(6, 2), (7, 2), (7, 0)} & set(overflow)
    assert "returned another sensor's coefficients" in caplog.text
    kinder = make_backend(BoardConfig(serial="B2", alive_map=alive_map, coefficient_buffer_bug=False))
    assert open_driver(kinder, drivers).info.coefficient_overflow == ()  # same geometry, own bytes


def test_config_validation(make_backend: MakeBackend, drivers: list[TakkTileDriver]) -> None:
    with pytest.raises(RecorderConfigError, match="legacy_fold and unwrap exclude each other"):
        TakkTileConfig(legacy_fold=True, unwrap=True)
    with pytest.raises(RecorderConfigError, match="rate_hz"):
        TakkTileConfig(rate_hz=0)
    with pytest.raises(
        RecorderConfigError, match=r"rate_hz 1000 is out of reach with 12 alive sensors: .* to 691 Hz"
    ):
        open_driver(make_backend(), drivers, rate_hz=1000)
