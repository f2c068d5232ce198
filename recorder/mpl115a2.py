"""MPL115A2 barometer maths (docs: docs/hardware.md §2): pure functions over numpy arrays.

Host direction: 4-byte frames -> 10-bit Padc/Tadc counts; 8 coefficient bytes -> a0 b1 b2 c12;
compensation -> kPa; Tadc -> degC; the legacy fold (§6.2) and modulo-1024 unwrapping (§6.4).
Chip direction (the emulated board uses these): kPa and Tadc -> Padc, degC -> Tadc, coefficients
-> register bytes, counts -> frame bytes.

Arrays hold one value per sensor on the last axis; coefficients broadcast against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from recorder.errors import CalibrationError, FrameLengthError

ADC_MODULUS: Final = 1024  # Padc and Tadc are 10-bit
FRAME_BYTES_PER_SENSOR: Final = 4  # registers 0x00..0x03: Padc MSB, LSB, Tadc MSB, LSB
COEFFICIENT_BYTES: Final = 8  # registers 0x04..0x0B: a0, b1, b2, c12 (MSB first)
PRESSURE_MIN_KPA: Final = 50.0  # Pcomp 0 -> 50 kPa ...
PRESSURE_SPAN_KPA: Final = 65.0  # ... Pcomp 1023 -> 115 kPa
PCOMP_FULL_SCALE: Final = 1023.0
TADC_AT_25C: Final = 498.0
TADC_PER_DEGC: Final = -5.35

# Fixed-point formats of §5.3: value = signed word / scale. c12's 14 significant bits are
# left-aligned in its 16-bit word, so the word is shifted right by 2 before scaling.
_A0_SCALE: Final = 2.0**3
_B1_SCALE: Final = 2.0**13
_B2_SCALE: Final = 2.0**14
_C12_SCALE: Final = 2.0**22
_C12_SHIFT: Final = 2

FloatArray = NDArray[np.float64]
CountArray = NDArray[np.int32]
Bytes = bytes | bytearray | memoryview


@dataclass(frozen=True, kw_only=True, eq=False)
class Coefficients:
    """Decoded compensation coefficients, one entry per sensor (1-D arrays of equal length)."""

    a0: FloatArray
    b1: FloatArray
    b2: FloatArray
    c12: FloatArray

    def __post_init__(self) -> None:
        shapes = {np.shape(v) for v in (self.a0, self.b1, self.b2, self.c12)}
        if len(shapes) != 1 or len(next(iter(shapes))) != 1:
            raise CalibrationError(f"coefficients must be 1-D arrays of one length, got {shapes}")

    @classmethod
    def of(cls, *, a0: ArrayLike, b1: ArrayLike, b2: ArrayLike, c12: ArrayLike) -> Coefficients:
        """Build from any array-likes (scalars become one-sensor arrays)."""
        as_1d = [np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (a0, b1, b2, c12)]
        return cls(a0=as_1d[0], b1=as_1d[1], b2=as_1d[2], c12=as_1d[3])

    def __len__(self) -> int:
        return int(self.a0.shape[0])

    def take(self, indices: ArrayLike) -> Coefficients:
        """The coefficients of the sensors at `indices`, in that order."""
        idx = np.asarray(indices, dtype=np.intp)
        return Coefficients(a0=self.a0[idx], b1=self.b1[idx], b2=self.b2[idx], c12=self.c12[idx])


# --- frames -----------------------------------------------------------------------------------


def decode_frame(frame: Bytes | NDArray[np.uint8]) -> tuple[CountArray, CountArray]:
    """(Padc, Tadc) per 4-byte chunk: value = (MSB << 2) | (LSB >> 6), each 0..1023."""
    raw = np.frombuffer(frame, dtype=np.uint8) if isinstance(frame, Bytes) else np.asarray(frame)
    if raw.size % FRAME_BYTES_PER_SENSOR:
        raise FrameLengthError(
            f"a TakkTile frame holds 4 bytes per sensor, got {raw.size} bytes "
            f"({raw.size % FRAME_BYTES_PER_SENSOR} left over)."
        )
    chunks = raw.reshape(-1, FRAME_BYTES_PER_SENSOR).astype(np.int32)
    padc = (chunks[:, 0] << 2) | (chunks[:, 1] >> 6)
    tadc = (chunks[:, 2] << 2) | (chunks[:, 3] >> 6)
    return padc, tadc


def encode_frame(padc: ArrayLike, tadc: ArrayLike) -> bytes:
    """The frame bytes a board sends for these counts (inverse of `decode_frame`)."""
    p = _counts(padc, "Padc")
    t = _counts(tadc, "Tadc")
    if p.shape != t.shape:
        raise ValueError(f"Padc and Tadc must have one shape, got {p.shape} and {t.shape}")
    chunks = np.stack([p >> 2, (p & 3) << 6, t >> 2, (t & 3) << 6], axis=-1)
    return chunks.astype(np.uint8).tobytes()


def _counts(values: ArrayLike, name: str) -> CountArray:
    arr = np.atleast_1d(np.asarray(values))
    if arr.size and (arr.min() < 0 or arr.max() >= ADC_MODULUS):
        raise ValueError(f"{name} counts must be 0..1023, got {arr.min()}..{arr.max()}")
    return arr.astype(np.int32)


# --- coefficients -----------------------------------------------------------------------------


def decode_coefficients(raw: Bytes | NDArray[np.uint8]) -> Coefficients:
    """Decode 8 register bytes per sensor (a0 MSB, a0 LSB, b1 ..., c12 LSB), n*8 bytes in all."""
    data = bytes(raw) if isinstance(raw, Bytes) else np.asarray(raw, dtype=np.uint8).tobytes()
    if len(data) % COEFFICIENT_BYTES:
        raise CalibrationError(f"coefficients come in 8-byte groups per sensor, got {len(data)} bytes.")
    words = np.frombuffer(data, dtype=">i2").reshape(-1, 4).astype(np.int32)
    return Coefficients(
        a0=words[:, 0] / _A0_SCALE,
        b1=words[:, 1] / _B1_SCALE,
        b2=words[:, 2] / _B2_SCALE,
        c12=(words[:, 3] >> _C12_SHIFT) / _C12_SCALE,
    )


def encode_coefficients(coefficients: Coefficients) -> NDArray[np.uint8]:
    """The chip's register bytes for these coefficients, shape (n, 8), rounded to the format."""
    words = np.stack(
        [
            _fixed(coefficients.a0, _A0_SCALE, 16, "a0"),
            _fixed(coefficients.b1, _B1_SCALE, 16, "b1"),
            _fixed(coefficients.b2, _B2_SCALE, 16, "b2"),
            _fixed(coefficients.c12, _C12_SCALE, 14, "c12") << _C12_SHIFT,
        ],
        axis=-1,
    )
    return np.frombuffer(words.astype(">i2").tobytes(), dtype=np.uint8).reshape(-1, 8)


def _fixed(values: FloatArray, scale: float, bits: int, name: str) -> NDArray[np.int32]:
    ints = np.rint(np.asarray(values, dtype=np.float64) * scale)
    low, high = -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    if ints.size and (ints.min() < low or ints.max() > high):
        raise CalibrationError(
            f"{name} must lie in [{low / scale:g}, {high / scale:g}] to fit the MPL115A2's "
            f"format, got {values.min():g}..{values.max():g}."
        )
    return ints.astype(np.int32)


def quantize_coefficients(coefficients: Coefficients) -> Coefficients:
    """The coefficients a chip can actually hold: the nearest values in its fixed-point formats."""
    return decode_coefficients(encode_coefficients(coefficients))


# --- compensation -----------------------------------------------------------------------------


def pcomp(padc: ArrayLike, tadc: ArrayLike, c: Coefficients) -> FloatArray:
    """Pcomp = a0 + (b1 + c12*Tadc)*Padc + b2*Tadc (datasheet, with c11 = c22 = 0)."""
    p = np.asarray(padc, dtype=np.float64)
    t = np.asarray(tadc, dtype=np.float64)
    return np.asarray(c.a0 + (c.b1 + c.c12 * t) * p + c.b2 * t, dtype=np.float64)


def pcomp_to_kpa(pcomp_counts: ArrayLike) -> FloatArray:
    """kPa = Pcomp * 65/1023 + 50."""
    scaled = np.asarray(pcomp_counts, dtype=np.float64) * (PRESSURE_SPAN_KPA / PCOMP_FULL_SCALE)
    return scaled + PRESSURE_MIN_KPA


def kpa_to_pcomp(pressure_kpa: ArrayLike) -> FloatArray:
    """Inverse of `pcomp_to_kpa`."""
    offset = np.asarray(pressure_kpa, dtype=np.float64) - PRESSURE_MIN_KPA
    return offset * (PCOMP_FULL_SCALE / PRESSURE_SPAN_KPA)


def pressure_kpa(padc: ArrayLike, tadc: ArrayLike, c: Coefficients) -> FloatArray:
    """Compensated absolute pressure in kPa."""
    return pcomp_to_kpa(pcomp(padc, tadc, c))


def padc_for_pressure(pressure: ArrayLike, tadc: ArrayLike, c: Coefficients) -> FloatArray:
    """The (unrounded, unwrapped) Padc a chip reports for `pressure` kPa at `tadc`."""
    t = np.asarray(tadc, dtype=np.float64)
    return (kpa_to_pcomp(pressure) - c.a0 - c.b2 * t) / (c.b1 + c.c12 * t)


def temperature_c(tadc: ArrayLike) -> FloatArray:
    """degC = (Tadc - 498) / -5.35 + 25."""
    return (np.asarray(tadc, dtype=np.float64) - TADC_AT_25C) / TADC_PER_DEGC + 25.0


def tadc_for_temperature(deg_c: ArrayLike) -> FloatArray:
    """The (unrounded) Tadc at `deg_c`: inverse of `temperature_c`."""
    return TADC_AT_25C + TADC_PER_DEGC * (np.asarray(deg_c, dtype=np.float64) - 25.0)


# --- counts: wrap, fold, unwrap ---------------------------------------------------------------


def wrap_adc(values: ArrayLike) -> CountArray:
    """Round and wrap modulo 1024, as the chip's 10-bit ADC output does under strong loads."""
    rounded = np.rint(np.asarray(values, dtype=np.float64)).astype(np.int64)
    return np.mod(rounded, ADC_MODULUS).astype(np.int32)


def fold_legacy(counts: ArrayLike) -> CountArray:
    """The TakkTile.py HEAD decode (§6.2): 10-bit two's complement then abs, i.e. v >= 512 -> 1024 - v."""
    v = np.asarray(counts).astype(np.int32)
    return np.where(v >= ADC_MODULUS // 2, ADC_MODULUS - v, v).astype(np.int32)


def unwrap_step(previous: ArrayLike | None, counts: ArrayLike) -> CountArray:
    """Unwrap one sample against the previous unwrapped one: take the smaller jump modulo 1024.

    A jump of exactly 512 is ambiguous; it resolves downwards (Padc falls as pressure rises).
    """
    raw = np.asarray(counts).astype(np.int32)
    if previous is None:
        return raw
    prev = np.asarray(previous).astype(np.int32)
    half = ADC_MODULUS // 2
    jump = np.mod(raw - prev + half, ADC_MODULUS) - half
    return np.asarray(prev + jump, dtype=np.int32)


def unwrap_series(counts: ArrayLike, axis: int = 0) -> NDArray[np.int64]:
    """Unwrap a whole series along `axis` (time); the first sample is taken as is."""
    raw = np.asarray(counts).astype(np.int64)
    if raw.shape[axis] == 0:
        return raw
    half = ADC_MODULUS // 2
    jumps = np.mod(np.diff(raw, axis=axis) + half, ADC_MODULUS) - half
    first = np.take(raw, [0], axis=axis)
    return np.concatenate([first, first + np.cumsum(jumps, axis=axis)], axis=axis)
