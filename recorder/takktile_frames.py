"""TakkTile frames on the host: bytes -> `RawFrame` (counts), `RawFrame` -> `PressureFrame` (kPa).

`FrameDecoder` checks a bulk frame's length against the alive map and keeps the unwrap state;
`TakkTileCalibrator` holds the decoded coefficients and the tare, compensates frames and
produces the trial's `calibration` record. Neither does I/O: a replay builds them from a trial's
metadata (`TakkTileCalibrator.from_metadata`) and feeds them recorded counts.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from recorder import mpl115a2
from recorder.errors import CalibrationError, FrameLengthError
from recorder.mpl115a2 import Coefficients
from schemas.metadata import BarometerCalibration, Calibration

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True, eq=False)
class RawFrame:
    """One bulk frame as received: per alive barometer, row-major (row 0..7, column 0..5)."""

    receive_ns: int  # time.monotonic_ns() right after the read returned
    sample_ns: int  # when its barometers sampled (recorder.takktile_clock), same clock
    pressure_adc: NDArray[np.uint16]  # 10-bit Padc as sent
    temperature_adc: NDArray[np.uint16]  # 10-bit Tadc as sent
    pressure_counts: NDArray[np.int32]  # Padc the calibration uses: unwrapped, or as sent
    valid: NDArray[np.bool_]  # False where the board sent 4 zero bytes (a failed sensor read)


@dataclass(frozen=True, kw_only=True, eq=False)
class PressureFrame:
    """The calibrated values of one raw frame (the fields of /takktile/pressure); NaN if invalid."""

    receive_ns: int
    pressure_kpa: FloatArray
    pressure_zeroed_kpa: FloatArray
    pressure_zeroed_counts: FloatArray  # Padc (legacy-folded if asked) minus the tare Padc
    temperature_c: FloatArray


@dataclass(frozen=True, kw_only=True, eq=False)
class Tare:
    """Zero offsets per barometer: medians over `frames` frames."""

    zero_kpa: FloatArray
    zero_adc: NDArray[np.int32]
    frames: int
    noise_counts: FloatArray | None = None  # per barometer, the Padc standard deviation over them


class FrameDecoder:
    """Turns bulk frames into `RawFrame`s for a board with `n_sensors` alive barometers."""

    def __init__(self, n_sensors: int, *, unwrap: bool = False, label: str = "TakkTile") -> None:
        self.n_sensors = n_sensors
        self.unwrap = unwrap
        self._label = label
        self._previous: NDArray[np.int32] | None = None
        self._seen: NDArray[np.bool_] | None = None
        self.legacy_frames = 0  # frames accepted after dropping all-zero chunks (old firmware)

    def reset(self) -> None:
        """Forget the unwrap history (the next frame is taken as is)."""
        self._previous = self._seen = None

    def decode(self, data: mpl115a2.Bytes, receive_ns: int, sample_ns: int | None = None) -> RawFrame:
        """Check the length (4 bytes per alive sensor) and decode; raise FrameLengthError."""
        raw = np.frombuffer(data, dtype=np.uint8)
        expected = 4 * self.n_sensors
        if raw.size != expected:
            raw = self._legacy_chunks(raw, expected)
        padc, tadc = mpl115a2.decode_frame(raw)
        return self.from_counts(receive_ns, padc, tadc, sample_ns=sample_ns)

    def _legacy_chunks(self, raw: NDArray[np.uint8], expected: int) -> NDArray[np.uint8]:
        # Firmware before commit 0f6c5a8 sent 4 zero bytes for dead cells; dropping them only
        # makes sense when exactly the alive sensors' chunks remain.
        if raw.size % 4 == 0:
            chunks = raw.reshape(-1, 4)
            kept = chunks[chunks.any(axis=1)]
            if kept.shape[0] == self.n_sensors:
                self.legacy_frames += 1
                return kept.reshape(-1)
        raise FrameLengthError(
            f"{self._label} sent a {raw.size}-byte frame but its {self.n_sensors} alive sensors "
            f"need {expected} bytes (4 each). The set of alive sensors may have changed: "
            "reconnect to rescan the board."
        )

    def _unwrap(self, counts: NDArray[np.int32], valid: NDArray[np.bool_]) -> NDArray[np.int32]:
        # A sensor is unwrapped against its last valid value; until it has one, taken as is.
        previous, seen = self._previous, self._seen
        if previous is None or seen is None:
            previous, seen = counts, np.zeros(counts.shape, dtype=bool)
        unwrapped = np.where(seen, mpl115a2.unwrap_step(previous, counts), counts)
        result = np.where(valid, unwrapped, previous).astype(np.int32)
        self._previous, self._seen = result, seen | valid
        return result

    def from_counts(
        self, receive_ns: int, padc: ArrayLike, tadc: ArrayLike, *, sample_ns: int | None = None
    ) -> RawFrame:
        """A RawFrame from decoded (or recorded) counts, unwrapping if configured; sampled at
        `sample_ns` (default: when received)."""
        p = np.asarray(padc).astype(np.uint16)
        t = np.asarray(tadc).astype(np.uint16)
        valid = (p != 0) | (t != 0)
        counts = self._unwrap(p.astype(np.int32), valid) if self.unwrap else p.astype(np.int32)
        return RawFrame(
            receive_ns=receive_ns,
            sample_ns=receive_ns if sample_ns is None else sample_ns,
            pressure_adc=p,
            temperature_adc=t,
            pressure_counts=counts,
            valid=valid,
        )


class TakkTileCalibrator:
    """Compensation coefficients and the tare of a board's alive barometers (row-major)."""

    def __init__(
        self,
        alive: Sequence[tuple[int, int]],
        coefficients: Coefficients,
        *,
        legacy_fold: bool = False,
        unwrap: bool = False,
        tare: Tare | None = None,
    ) -> None:
        if len(alive) != len(coefficients):
            raise CalibrationError(f"{len(alive)} alive sensors but {len(coefficients)} sets of coefficients")
        self.alive = tuple(alive)
        self.coefficients = coefficients
        self.legacy_fold = legacy_fold
        self.unwrap = unwrap
        self._tare = tare or self._no_tare()

    def _no_tare(self) -> Tare:
        n = len(self.alive)
        return Tare(zero_kpa=np.zeros(n), zero_adc=np.zeros(n, dtype=np.int32), frames=0)

    @property
    def tare(self) -> Tare:
        return self._tare

    @property
    def tared(self) -> bool:
        return self._tare.frames > 0

    def clear_tare(self) -> None:
        self._tare = self._no_tare()

    def compensate(self, frame: RawFrame) -> tuple[FloatArray, FloatArray]:
        """(kPa, degC) per barometer; NaN where the frame's read failed."""
        kpa = mpl115a2.pressure_kpa(frame.pressure_counts, frame.temperature_adc, self.coefficients)
        deg_c = mpl115a2.temperature_c(frame.temperature_adc)
        return np.where(frame.valid, kpa, np.nan), np.where(frame.valid, deg_c, np.nan)

    def counts(self, frame: RawFrame) -> FloatArray:
        """The Padc the zeroed-counts signal starts from (legacy-folded if configured)."""
        c = mpl115a2.fold_legacy(frame.pressure_counts) if self.legacy_fold else frame.pressure_counts
        return np.where(frame.valid, c.astype(np.float64), np.nan)

    def calibrate(self, frame: RawFrame) -> PressureFrame:
        kpa, deg_c = self.compensate(frame)
        return PressureFrame(
            receive_ns=frame.receive_ns,
            pressure_kpa=kpa,
            pressure_zeroed_kpa=kpa - self._tare.zero_kpa,
            pressure_zeroed_counts=self.counts(frame) - self._tare.zero_adc,
            temperature_c=deg_c,
        )

    def calibrate_many(self, frames: Sequence[RawFrame]) -> list[PressureFrame]:
        """`calibrate` of each frame (frames of one width), in one pass over stacked arrays: the
        same element-wise arithmetic, so the same values, for a replay's whole recording at once."""
        if not frames:
            return []
        counts = np.stack([f.pressure_counts for f in frames])
        tadc = np.stack([f.temperature_adc for f in frames])
        valid = np.stack([f.valid for f in frames])
        kpa = np.where(valid, mpl115a2.pressure_kpa(counts, tadc, self.coefficients), np.nan)
        deg_c = np.where(valid, mpl115a2.temperature_c(tadc), np.nan)
        folded = mpl115a2.fold_legacy(counts) if self.legacy_fold else counts
        zeroed_counts = np.where(valid, folded.astype(np.float64), np.nan) - self._tare.zero_adc
        zeroed_kpa = kpa - self._tare.zero_kpa
        return [
            PressureFrame(
                receive_ns=f.receive_ns,
                pressure_kpa=kpa[i],
                pressure_zeroed_kpa=zeroed_kpa[i],
                pressure_zeroed_counts=zeroed_counts[i],
                temperature_c=deg_c[i],
            )
            for i, f in enumerate(frames)
        ]

    def take_tare(self, frames: Sequence[RawFrame]) -> Tare:
        """Zero offsets from the per-sensor median over `frames` (failed reads ignored); stored.

        A sensor that failed in every frame gets a NaN kPa offset (and 0 counts), so its zeroed
        values stay NaN rather than pretending to be zero-referenced.
        """
        if not frames:
            raise CalibrationError("a tare needs at least one frame")
        kpa = np.stack([self.compensate(f)[0] for f in frames])
        counts = np.stack([self.counts(f) for f in frames])
        never = np.isnan(kpa).all(axis=0)
        if never.any():
            log.warning(
                "tare: sensors %s failed to read in all %d frames; their zeroed values stay NaN",
                [self.alive[i] for i in np.flatnonzero(never)],
                len(frames),
            )
        with warnings.catch_warnings():  # all-NaN columns are expected and handled above
            warnings.simplefilter("ignore", RuntimeWarning)
            zero_kpa = np.nanmedian(kpa, axis=0)
            zero_adc = np.nan_to_num(np.rint(np.nanmedian(counts, axis=0)))
            # How much each sensor's counts move at rest: what "at noise level" means for it.
            valid = np.stack([f.valid for f in frames])
            noise = np.nanstd(np.where(valid, counts, np.nan), axis=0) if len(frames) > 1 else None
        self._tare = Tare(
            zero_kpa=zero_kpa, zero_adc=zero_adc.astype(np.int32), frames=len(frames), noise_counts=noise
        )
        log.info("tared %d barometers over %d frames", len(self.alive), len(frames))
        return self._tare

    def to_metadata(self) -> Calibration:
        """The trial's `calibration` record."""
        c = self.coefficients
        barometers = tuple(
            BarometerCalibration(
                row=row,
                column=column,
                a0=float(c.a0[i]),
                b1=float(c.b1[i]),
                b2=float(c.b2[i]),
                c12=float(c.c12[i]),
                zero_kpa=float(self._tare.zero_kpa[i]),
                zero_adc=int(self._tare.zero_adc[i]),
                zero_noise_counts=_finite_or_none(self._tare.noise_counts, i),
            )
            for i, (row, column) in enumerate(self.alive)
        )
        return Calibration(barometers=barometers, legacy_fold=self.legacy_fold, unwrap=self.unwrap)

    @classmethod
    def from_metadata(cls, calibration: Calibration) -> TakkTileCalibrator:
        """Rebuild from a trial's `calibration` record (tare included if it has one)."""
        b = calibration.barometers
        coefficients = Coefficients.of(
            a0=[x.a0 for x in b], b1=[x.b1 for x in b], b2=[x.b2 for x in b], c12=[x.c12 for x in b]
        )
        zero_kpa = np.array([x.zero_kpa for x in b], dtype=np.float64)
        zero_adc = np.array([x.zero_adc for x in b], dtype=np.int32)
        tared = bool(zero_kpa.any() or zero_adc.any())
        return cls(
            [(x.row, x.column) for x in b],
            coefficients,
            legacy_fold=calibration.legacy_fold,
            unwrap=calibration.unwrap,
            tare=Tare(zero_kpa=zero_kpa, zero_adc=zero_adc, frames=1 if tared else 0),
        )


def _finite_or_none(values: FloatArray | None, i: int) -> float | None:
    if values is None or not np.isfinite(values[i]):
        return None
    return round(float(values[i]), 4)
