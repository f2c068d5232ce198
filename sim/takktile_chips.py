"""The barometers of an emulated TakkTile board: coefficients, and the frame bytes they produce.

Each alive sensor gets factory-like coefficients drawn from a seed (rounded to the chip's
fixed-point formats, so the host decodes exactly what the chip uses), and turns a true pressure
and temperature into Padc/Tadc the way an MPL115A2 does: the inverse of the compensation, noise,
rounding and the 10-bit wrap. A replayed board's chips hold the recorded trial's coefficients
instead (`coefficient_bytes`) and send the recorded counts as they are (`RecordedCounts`).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from recorder.mpl115a2 import (
    COEFFICIENT_BYTES,
    Coefficients,
    decode_coefficients,
    encode_coefficients,
    encode_frame,
    padc_for_pressure,
    pressure_kpa,
    tadc_for_temperature,
    wrap_adc,
)
from recorder.mpl115a2 import temperature_c as celsius_of_tadc
from sim.takktile_sources import ROOM_TEMPERATURE_C, RecordedCounts, SampleLike

# Typical coefficients and their spread across chips (docs/hardware.md §5).
_TYPICAL = {"a0": (2000.0, 60.0), "b1": (-2.4, 0.08), "b2": (-0.9, 0.04), "c12": (8e-4, 4e-5)}
_COEFFICIENT_BUFFER_BYTES = 256  # the firmware's uint8-indexed coefficient buffer (§4)


def alive_sensors(alive_map: Sequence[int]) -> list[tuple[int, int]]:
    """(row, column) of each alive sensor, row-major: the order of a frame's chunks."""
    return [(r, c) for r, mask in enumerate(alive_map) for c in range(6) if mask >> c & 1]


def coefficient_memory(
    *, a0: Sequence[float], b1: Sequence[float], b2: Sequence[float], c12: Sequence[float]
) -> bytes:
    """The register bytes (8 per sensor) of chips holding these decoded coefficients; ValueError
    for values outside the chip's fixed-point formats (the maths' CalibrationError is one)."""
    return encode_coefficients(Coefficients.of(a0=a0, b1=b1, b2=b2, c12=c12)).tobytes()


def compensated(
    padc: npt.ArrayLike, tadc: npt.ArrayLike, coefficient_bytes: bytes
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """kPa and °C of counts (one sensor per entry of the last axis), compensated with the
    chips' coefficients as the host does."""
    c = decode_coefficients(coefficient_bytes)
    kpa = pressure_kpa(np.asarray(padc), np.asarray(tadc), c)
    return np.asarray(kpa, dtype=np.float64), np.asarray(celsius_of_tadc(np.asarray(tadc)), dtype=np.float64)


class SensorBank:
    """The alive MPL115A2s of one board."""

    def __init__(
        self,
        *,
        alive: Sequence[tuple[int, int]],
        serial: str,
        seed: int,
        fed_rows: Sequence[int],
        ambient_kpa: float,
        noise_counts: float,
        temperature_noise_counts: float,
        coefficient_bytes: bytes = b"",
    ) -> None:
        self.alive = list(alive)
        stream = [seed, zlib.crc32(serial.encode())]
        rng = np.random.default_rng(stream)
        n = len(self.alive)
        if coefficient_bytes:  # given (a replayed trial's chips): the board's own memory
            if len(coefficient_bytes) != n * COEFFICIENT_BYTES:
                raise ValueError(
                    f"{n} alive sensors hold {n * COEFFICIENT_BYTES} coefficient bytes, "
                    f"got {len(coefficient_bytes)}"
                )
            self.coefficient_bytes = np.frombuffer(coefficient_bytes, dtype=np.uint8).reshape(n, 8)
        else:
            drawn = Coefficients.of(**{k: rng.normal(m, s, n) for k, (m, s) in _TYPICAL.items()})
            self.coefficient_bytes = encode_coefficients(drawn)  # (n, 8): registers 0x04..0x0B
        self.coefficients = decode_coefficients(self.coefficient_bytes)
        self._noise = np.random.default_rng([*stream, 1])
        self._noise_counts = noise_counts
        self._temperature_noise_counts = temperature_noise_counts
        self._fed = np.array([r in fed_rows for r, _ in self.alive], dtype=bool)
        self._columns = np.array([c for _, c in self.alive], dtype=np.intp)
        self._ambient_kpa = ambient_kpa

    def true_pressures_kpa(self, sample: SampleLike | None) -> tuple[np.ndarray, float]:
        """Per alive sensor the pressure it feels, and the board's temperature."""
        if sample is None:
            return np.full(len(self.alive), self._ambient_kpa), ROOM_TEMPERATURE_C
        if isinstance(sample, RecordedCounts):
            padc, tadc = self._recorded(sample)
            kpa, celsius = compensated(padc.tolist(), tadc.tolist(), self.coefficient_bytes.tobytes())
            return kpa, float(np.mean(celsius))
        _, taxels_kpa, temperature_c = sample
        taxels = np.asarray(taxels_kpa, dtype=np.float64)
        if taxels.shape != (6,):
            raise ValueError(f"a pressure sample holds 6 taxels, got shape {taxels.shape}")
        kpa = np.where(self._fed, taxels[self._columns], self._ambient_kpa)
        return kpa, float(temperature_c)

    def _recorded(self, sample: RecordedCounts) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int32]]:
        padc = np.asarray(sample.padc, dtype=np.int32)
        tadc = np.asarray(sample.tadc, dtype=np.int32)
        n = len(self.alive)
        if padc.shape != (n,) or tadc.shape != (n,):
            raise ValueError(f"a recorded frame of this board holds {n} Padc and Tadc, got {padc.shape}")
        if (
            min(padc.min(initial=0), tadc.min(initial=0)) < 0
            or max(padc.max(initial=0), tadc.max(initial=0)) > 1023
        ):
            raise ValueError("recorded counts must be 0..1023")
        return padc, tadc

    def mask(self, cells: Iterable[tuple[int, int]]) -> npt.NDArray[np.bool_]:
        """Per alive sensor (row-major), whether it is one of `cells`."""
        wanted = set(cells)
        return np.array([rc in wanted for rc in self.alive], dtype=bool)

    def frame(
        self,
        sample: SampleLike | None,
        *,
        read: npt.NDArray[np.bool_] | None = None,
        zeros: npt.NDArray[np.bool_] | None = None,
    ) -> bytes:
        """One bulk frame: 4 bytes per sensor in `read` (all alive ones by default), row-major;
        sensors in `zeros` send four zero bytes (older firmware's failed reads)."""
        if isinstance(sample, RecordedCounts):  # what the chips converted then, noise and all
            padc_r, tadc_r = self._recorded(sample)
            chunks = np.frombuffer(encode_frame(padc_r, tadc_r), dtype=np.uint8).reshape(-1, 4).copy()
            if zeros is not None:
                chunks[zeros] = 0
            return (chunks if read is None else chunks[read]).tobytes()
        kpa, temperature_c = self.true_pressures_kpa(sample)
        n = len(self.alive)
        t_noise = self._noise.normal(0.0, self._temperature_noise_counts, n)
        tadc = np.clip(np.rint(tadc_for_temperature(temperature_c) + t_noise), 0, 1023)
        p_noise = self._noise.normal(0.0, self._noise_counts, n)
        padc = wrap_adc(padc_for_pressure(kpa, tadc, self.coefficients) + p_noise)
        chunks = np.frombuffer(encode_frame(padc, tadc.astype(np.int32)), dtype=np.uint8)
        chunks = chunks.reshape(-1, 4).copy()
        if zeros is not None:
            chunks[zeros] = 0
        return (chunks if read is None else chunks[read]).tobytes()

    def coefficients_at(
        self,
        row: int,
        column: int,
        *,
        buffer_bug: bool,
        cells: Sequence[tuple[int, int]] | None = None,
    ) -> bytes:
        """The 8 bytes a GET_CALIBRATION(row, column) request returns (zeros for a dead cell).

        The firmware re-reads the coefficients of the sensors its last scan found alive (`cells`,
        default every alive sensor). With `buffer_bug` its layout is reproduced: offset
        40*row + 8*column in a 256-byte buffer, written in row-major order, so with 6 columns a
        row's column 5 is overwritten by the next row's column 0 and rows 6-7 wrap onto rows 0-1.
        """
        present = self.alive if cells is None else [rc for rc in self.alive if rc in set(cells)]
        if not buffer_bug:
            if (row, column) not in present:
                return bytes(8)
            return bytes(self.coefficient_bytes[self.alive.index((row, column))])
        buffer = bytearray(_COEFFICIENT_BUFFER_BYTES)
        for rc in present:
            at = buffer_offset(*rc)
            buffer[at : at + 8] = bytes(self.coefficient_bytes[self.alive.index(rc)])
        at = buffer_offset(row, column)
        return bytes(buffer[at : at + 8])


def buffer_offset(row: int, column: int) -> int:
    """Where the firmware keeps a sensor's coefficients: `uint8_t 40*row + 8*column`."""
    return (40 * row + 8 * column) & 0xFF
