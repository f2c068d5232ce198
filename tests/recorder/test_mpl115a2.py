"""MPL115A2 maths: the datasheet example, the inverse used by the emulator, fold and unwrap."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from recorder import mpl115a2 as m
from recorder.errors import CalibrationError, FrameLengthError

# docs/hardware.md §2: a0 = 0x3ECE, b1 = 0xB3F9, b2 = 0xC517, c12 = 0x33C8; Padc 0x6680, Tadc 0x7EC0.
EXAMPLE_COEFFICIENTS = bytes.fromhex("3ECE B3F9 C517 33C8")
EXAMPLE_FRAME = bytes.fromhex("6680 7EC0")

TYPICAL = m.Coefficients.of(a0=2000.0, b1=-2.4, b2=-0.9, c12=8e-4)


def test_datasheet_example_decodes_to_96_59_kpa() -> None:
    c = m.decode_coefficients(EXAMPLE_COEFFICIENTS)
    assert c.a0[0] == 2009.75
    assert c.b1[0] == pytest.approx(-2.37585, abs=1e-5)
    assert c.b2[0] == pytest.approx(-0.92047, abs=1e-5)
    assert c.c12[0] == pytest.approx(0.000790, abs=1e-6)
    padc, tadc = m.decode_frame(EXAMPLE_FRAME)
    assert (padc[0], tadc[0]) == (410, 507)
    assert m.pcomp(padc, tadc, c)[0] == pytest.approx(733.2, abs=0.05)
    assert m.pressure_kpa(padc, tadc, c)[0] == pytest.approx(96.59, abs=0.01)


def test_frame_decode_ignores_the_six_low_bits() -> None:
    padc, tadc = m.decode_frame(bytes([0x66, 0xBF, 0x7E, 0xFF]))
    assert (padc[0], tadc[0]) == (410 | 2, 507 | 3)
    noisy = bytes([0x66, 0x80 | 0x3F, 0x7E, 0xC0 | 0x15])
    assert [int(v[0]) for v in m.decode_frame(noisy)] == [410, 507]


def test_frame_of_wrong_length_is_refused() -> None:
    with pytest.raises(FrameLengthError, match="4 bytes per sensor, got 6 bytes"):
        m.decode_frame(bytes(6))


def test_c12_uses_14_left_aligned_bits_and_negative_values() -> None:
    c = m.decode_coefficients(bytes.fromhex("0000 0000 0000 FFFC"))
    assert c.c12[0] == -1 / 2**22
    c = m.decode_coefficients(bytes.fromhex("8000 8000 8000 8000"))
    assert (c.a0[0], c.b1[0], c.b2[0], c.c12[0]) == (-4096.0, -4.0, -2.0, -(2**13) / 2**22)


def test_temperature_scale() -> None:
    assert m.temperature_c(498)[()] == 25.0
    assert m.temperature_c(498 - 5.35)[()] == pytest.approx(26.0)
    assert m.tadc_for_temperature(30.0)[()] == pytest.approx(498 - 5 * 5.35)


counts = st.lists(st.tuples(st.integers(0, 1023), st.integers(0, 1023)), max_size=48)


@given(counts)
def test_frame_encoding_round_trips(pairs: list[tuple[int, int]]) -> None:
    padc = [p for p, _ in pairs]
    tadc = [t for _, t in pairs]
    data = m.encode_frame(padc, tadc)
    assert len(data) == 4 * len(pairs)
    decoded = m.decode_frame(data)
    assert decoded[0].tolist() == padc
    assert decoded[1].tolist() == tadc


words = st.tuples(
    st.integers(-(2**15), 2**15 - 1),
    st.integers(-(2**15), 2**15 - 1),
    st.integers(-(2**15), 2**15 - 1),
    st.integers(-(2**13), 2**13 - 1),
)


@given(st.lists(words, min_size=1, max_size=12))
def test_coefficient_bytes_round_trip(sensors: list[tuple[int, int, int, int]]) -> None:
    raw = b"".join(
        a.to_bytes(2, "big", signed=True)
        + b.to_bytes(2, "big", signed=True)
        + c.to_bytes(2, "big", signed=True)
        + (d << 2).to_bytes(2, "big", signed=True)
        for a, b, c, d in sensors
    )
    coefficients = m.decode_coefficients(raw)
    assert m.encode_coefficients(coefficients).tobytes() == raw


def test_coefficients_outside_the_format_are_refused() -> None:
    with pytest.raises(CalibrationError, match=r"b1 must lie in \[-4, 3.99988\]"):
        m.encode_coefficients(m.Coefficients.of(a0=0, b1=-4.5, b2=0, c12=0))
    with pytest.raises(CalibrationError, match="8-byte groups"):
        m.decode_coefficients(bytes(9))


def test_quantisation_is_idempotent_and_close() -> None:
    q = m.quantize_coefficients(TYPICAL)
    assert abs(q.b1[0] - TYPICAL.b1[0]) <= 0.5 / 2**13
    assert abs(q.c12[0] - TYPICAL.c12[0]) <= 0.5 / 2**22
    again = m.quantize_coefficients(q)
    assert np.array_equal(again.a0, q.a0) and np.array_equal(again.c12, q.c12)


@settings(max_examples=200)
@given(
    kpa=st.floats(50.0, 140.0),
    tadc=st.integers(380, 620),
    a0=st.floats(1800, 2200),
    b1=st.floats(-2.7, -2.1),
    b2=st.floats(-1.0, -0.8),
    c12=st.floats(7e-4, 9e-4),
)
def test_inverse_compensation_round_trips(
    *, kpa: float, tadc: int, a0: float, b1: float, b2: float, c12: float
) -> None:
    c = m.Coefficients.of(a0=a0, b1=b1, b2=b2, c12=c12)
    padc = m.padc_for_pressure(kpa, tadc, c)
    assert m.pressure_kpa(padc, tadc, c)[0] == pytest.approx(kpa, abs=1e-9)
    # Rounding to a whole count costs at most half a count's worth: |dkPa/dPadc| / 2.
    per_count_kpa = abs(b1 + c12 * tadc) * m.PRESSURE_SPAN_KPA / m.PCOMP_FULL_SCALE
    rounded = m.pressure_kpa(np.rint(padc), tadc, c)[0]
    assert abs(rounded - kpa) <= per_count_kpa / 2 + 1e-9


@given(st.floats(-40.0, 105.0))
def test_temperature_round_trips(deg_c: float) -> None:
    assert m.temperature_c(m.tadc_for_temperature(deg_c))[()] == pytest.approx(deg_c)


def test_padc_falls_as_pressure_rises() -> None:
    tadc = 498
    assert m.padc_for_pressure(120.0, tadc, TYPICAL)[0] < m.padc_for_pressure(100.0, tadc, TYPICAL)[0]


def test_wrap_is_modulo_1024_after_rounding() -> None:
    assert m.wrap_adc([-1.0, -0.4, 1023.4, 1023.6, 1024.0, 2050.0]).tolist() == [
        1023,
        0,
        1023,
        0,
        0,
        2,
    ]


def test_legacy_fold_edges() -> None:
    assert m.fold_legacy([0, 1, 511, 512, 513, 1000, 1023]).tolist() == [
        0,
        1,
        511,
        512,
        511,
        24,
        1,
    ]


def test_unwrap_step_takes_the_smaller_jump() -> None:
    assert m.unwrap_step(None, [700]).tolist() == [700]
    assert m.unwrap_step([5], [1020]).tolist() == [-4]  # down through 0
    assert m.unwrap_step([1020], [3]).tolist() == [1027]  # up through 1023
    assert m.unwrap_step([-4], [1000]).tolist() == [-24]  # already unwrapped history
    assert m.unwrap_step([100], [600]).tolist() == [600]  # 500 < 512: a real jump
    assert m.unwrap_step([0], [512]).tolist() == [-512]  # the tie resolves downwards
    assert m.unwrap_step([0, 1000], [100, 10]).tolist() == [100, 1034]


@given(
    start=st.integers(0, 1023),
    steps=hnp.arrays(np.int64, st.integers(1, 200), elements=st.integers(-300, 300)),
)
def test_unwrap_series_recovers_a_walk(start: int, steps: np.ndarray) -> None:
    walk = start + np.concatenate([[0], np.cumsum(steps)])
    wrapped = np.mod(walk, 1024)
    assert m.unwrap_series(wrapped).tolist() == walk.tolist()
    previous = None
    for raw, expected in zip(wrapped, walk, strict=True):
        previous = m.unwrap_step(previous, [raw])
        assert int(previous[0]) == expected


def test_unwrap_series_per_sensor_columns() -> None:
    series = np.array([[10, 1000], [1020, 10], [1000, 30]])
    assert m.unwrap_series(series).tolist() == [[10, 1000], [-4, 1034], [-24, 1054]]
    assert m.unwrap_series(np.zeros((0, 3))).shape == (0, 3)
