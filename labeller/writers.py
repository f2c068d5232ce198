"""Pass two of the export: the per-format writers, fed one trial at a time.

Each trial's staged samples are read back (only the columns needed), its valid windows found again
and the balanced number per class picked with the trial's own seeded generator; then every format
gets that trial's share. Everything is streamed: nothing per window outlives the trial.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

from labeller import export_mat, export_npy, export_parquet
from labeller.balance import select, trial_rng
from labeller.card import TrialEntry
from labeller.config import SPLITS, ExportConfig, Format, NpyLayout
from labeller.errors import LabellerError
from labeller.frames import vector_columns
from labeller.index import TrialIndex
from labeller.label import SLIP_TYPES
from labeller.windows import gather, window_ends
from schemas.version import slipkit_version

log = logging.getLogger(__name__)

F32 = npt.NDArray[np.float32]
MAT_SINGLE_WINDOW = (
    "its only kept window is left out of mat/ (the thesis loader fails with AxisError on a "
    "data.mat of one window); it is in the other formats"
)
#: Per-window arrays of a split besides the pressure: name -> (dtype, shape after N).
SMALL_ARRAYS: dict[str, tuple[type[np.generic], tuple[int, ...]]] = {
    "labels": (np.int8, ()),
    "slip": (np.float32, (3,)),
    "slip_type": (np.int8, ()),
    "trial_index": (np.int32, ()),
    "end_row": (np.int32, ()),
}


class TrialWindows:
    """The kept windows of one trial and the per-sample arrays they are cut from."""

    def __init__(self, item: TrialIndex, frame: pl.DataFrame, config: ExportConfig) -> None:
        segment = frame.get_column("segment").to_numpy()
        starts = np.ones(len(segment), dtype=np.bool_)
        starts[1:] = segment[1:] != segment[:-1]
        valid = window_ends(frame.get_column("labelled").to_numpy(), starts, config.window.length)
        if len(valid) != sum(item.windows):
            raise LabellerError(
                f"the staged samples of {item.trial_id} disagree with pass one; was the export's "
                "build directory modified meanwhile?"
            )
        slip = frame.get_column("slip").gather(valid).cast(pl.Int8).to_numpy()
        chosen = select(slip, np.asarray(item.kept, dtype=np.int64), trial_rng(config.seed, item.trial_id))
        self.ends = valid[chosen]
        self.labels = slip[chosen].astype(np.int8)
        self.kinds = frame.get_column("slip_type").to_physical().gather(self.ends).to_numpy().astype(np.int8)
        velocity = frame.select("sensor_vx_mps", "sensor_vy_mps", "sensor_wz_radps").to_numpy()
        self.slip: npt.NDArray[np.float64] = velocity[self.ends]


class DatasetWriters:
    """The per-format writers of pass two."""

    def __init__(self, root: Path, indexed: list[TrialIndex], config: ExportConfig) -> None:
        self.root = root
        self.config = config
        self.formats = set(config.formats)
        self.width = config.window.length
        self.tensors: dict[str, dict[str, export_npy.NpyStreamWriter]] = {}  # windows layout
        self.samples: dict[str, dict[str, export_npy.NpyAppendWriter]] = {}  # samples layout
        self.small: dict[str, dict[str, export_npy.NpyStreamWriter]] = {}
        self.table: dict[tuple[str, str, str, str], int] = {}
        self.mat_dropped: list[tuple[str, str]] = []  # (trial id, why no data.mat was written)
        self.mat_header = f"MATLAB 5.0 MAT-file, written by slipkit {slipkit_version()}"
        self.background: export_npy.BackgroundWriter | None = None
        if Format.NPY in self.formats:
            self._open_npy(indexed)

    def _open_npy(self, indexed: list[TrialIndex]) -> None:
        quantities = ["counts", *(["kpa"] if self.config.npy_kpa else [])]
        materialised = self.config.npy_layout is NpyLayout.WINDOWS
        if materialised:
            self.background = export_npy.BackgroundWriter((self.config.windows_per_batch, self.width, 6))
        small = dict(SMALL_ARRAYS)
        if not materialised:
            small["window_start"] = (np.int64, ())
        for split in SPLITS:
            n = sum(sum(i.kept) for i in indexed if i.split == split)
            folder = export_npy.split_dir(self.root, split)
            if materialised:
                self.tensors[split] = {
                    q: export_npy.NpyStreamWriter(
                        folder / f"pressure_{q}.npy", (n, self.width, 6), np.float32
                    ).open()
                    for q in quantities
                }
            else:
                self.samples[split] = {
                    q: export_npy.NpyAppendWriter(folder / f"samples_{q}.npy", (6,), np.float32).open()
                    for q in quantities
                }
            self.small[split] = {
                name: export_npy.NpyStreamWriter(folder / f"{name}.npy", (n, *tail), dtype).open()
                for name, (dtype, tail) in small.items()
            }

    def columns(self) -> list[str]:
        """The staged columns pass two reads."""
        wanted = ["stamp_ns", "segment", "labelled", "slip", "slip_type"]
        wanted += ["sensor_vx_mps", "sensor_vy_mps", "sensor_wz_radps"]
        if self.formats & {Format.NPY, Format.MAT}:
            wanted += vector_columns("pressure_zeroed_counts")
        if Format.NPY in self.formats and self.config.npy_kpa:
            wanted += vector_columns("pressure_zeroed_kpa")
        if Format.MAT in self.formats:
            wanted += vector_columns("temperature_c")
        return wanted

    def add(self, index: int, item: TrialIndex) -> None:
        """Write one trial's share of every format."""
        frame = pl.read_parquet(item.staged, columns=self.columns())
        windows = TrialWindows(item, frame, self.config)
        c = item.conditions
        for kind, count in zip(*np.unique(windows.kinds, return_counts=True), strict=True):
            key = (item.split, SLIP_TYPES[int(kind)], c.speed_bin, c.curvature)
            self.table[key] = self.table.get(key, 0) + int(count)
        if Format.PARQUET in self.formats:
            self._add_parquet(item, windows)
        if not self.formats & {Format.NPY, Format.MAT}:
            return
        counts = frame.select(vector_columns("pressure_zeroed_counts")).to_numpy().astype(np.float32)
        if Format.NPY in self.formats:
            sources = {"counts": counts}
            if self.config.npy_kpa:
                kpa = frame.select(vector_columns("pressure_zeroed_kpa")).to_numpy()
                sources["kpa"] = kpa.astype(np.float32)
            self._add_npy(index, item, windows, sources)
        if Format.MAT in self.formats and len(windows.ends) == 1:
            # The thesis loader squeezes the window axis away and fails (AxisError) on one window.
            self.mat_dropped.append((item.trial_id, MAT_SINGLE_WINDOW))
            log.info("%s: no data.mat for its single window", item.trial_id)
        elif Format.MAT in self.formats and len(windows.ends):
            self._add_mat(item, windows, frame, counts)

    def _add_parquet(self, item: TrialIndex, windows: TrialWindows) -> None:
        table = pl.DataFrame(
            {
                "trial": pl.repeat(item.trial_id, len(windows.ends), dtype=pl.String, eager=True),
                "end_row": pl.Series(windows.ends, dtype=pl.UInt32),
                "label": pl.Series(windows.labels, dtype=pl.Int8),
            }
        )
        path = export_parquet.partition(self.root, "windows", item.split) / f"{item.trial_id}.parquet"
        export_parquet.write_table(table, path)

    def _add_npy(self, index: int, item: TrialIndex, windows: TrialWindows, sources: dict[str, F32]) -> None:
        ends = windows.ends
        small = self.small[item.split]
        if self.config.npy_layout is NpyLayout.WINDOWS:
            self._add_tensors(item, ends, sources)
        else:
            covered = export_npy.covered_rows(ends, self.width, len(sources["counts"]))
            # A window's first row, counted among the covered rows, plus the rows written before.
            first = (np.cumsum(covered, dtype=np.int64) - 1)[ends - (self.width - 1)]
            offsets = {q: w.write(sources[q][covered]) for q, w in self.samples[item.split].items()}
            small["window_start"].write(first + offsets["counts"])
        small["labels"].write(windows.labels)
        small["slip"].write(windows.slip.astype(np.float32))
        small["slip_type"].write(windows.kinds)
        small["trial_index"].write(np.full(len(ends), index, dtype=np.int32))
        small["end_row"].write(ends.astype(np.int32))

    def _add_tensors(self, item: TrialIndex, ends: npt.NDArray[np.int64], sources: dict[str, F32]) -> None:
        """The windows layout: every window gathered into the (N, W, 6) tensors."""
        assert self.background is not None  # opened with the windows layout
        batch = self.config.windows_per_batch
        for start in range(0, len(ends), batch):
            chunk = ends[start : start + batch]
            for name, writer in self.tensors[item.split].items():
                buffer, array = self.background.take_buffer()
                rows = gather(sources[name], chunk, self.width, out=array[: len(chunk)])
                self.background.put(writer, rows, buffer)

    def _add_mat(self, item: TrialIndex, windows: TrialWindows, frame: pl.DataFrame, counts: F32) -> None:
        ends = windows.ends
        stamps = frame.get_column("stamp_ns").to_numpy()
        export_mat.write_data_mat(
            export_mat.mat_dir(self.root, item.split, item.conditions) / "data.mat",
            material=item.conditions.material,
            time_s=(stamps[ends] - stamps[0]).astype(np.float64) / 1e9,
            pressure=gather(counts, ends, self.width).astype(np.float32),
            temperature_c=frame.select(vector_columns("temperature_c")).to_numpy()[ends],
            slip=windows.slip.astype(np.float64),
            header=self.mat_header,
        )

    def _close(self) -> None:
        if self.background is not None:
            self.background.close()
            self.background = None
        for writers in (*self.tensors.values(), *self.small.values()):
            for writer in writers.values():
                writer.close()
        for appending in self.samples.values():
            for samples in appending.values():
                samples.close()

    def abort(self) -> None:
        """Stop the writer thread after an error (the build directory is then removed)."""
        try:
            self._close()
        except Exception as exc:  # the original error matters more
            log.debug("npy writers after an error: %s", exc)

    def finish(self, indexed: list[TrialIndex]) -> None:
        """Close the npy files; write npy/trials.json and the trials tables."""
        self._close()
        if Format.NPY in self.formats:
            ids = json.dumps([i.trial_id for i in indexed], indent=2) + "\n"
            (self.root / "npy" / "trials.json").write_text(ids, encoding="utf-8")
            export_npy.write_layout(self.root, str(self.config.npy_layout), self.width)
        if Format.PARQUET in self.formats:
            for split in SPLITS:
                members = [i for i in indexed if i.split == split]
                export_parquet.write_split_table(self.root, "trials", split, trials_frame(members))


def trials_frame(members: list[TrialIndex]) -> pl.DataFrame:
    """The trials table of one split."""
    schema: dict[str, Any] = {
        "trial": pl.String,
        "file": pl.String,
        "sha256": pl.String,
        "surface": pl.String,
        "curvature": pl.String,
        "maneuver": pl.String,
        "material": pl.String,
        "speed_bin": pl.String,
        "speed_mps": pl.Float64,
        "direction_deg": pl.Float64,
        "target_force_n": pl.Float64,
        "samples": pl.UInt32,
        "labelled": pl.UInt32,
        "slip_samples": pl.UInt32,
        "invalid_samples": pl.UInt32,
        "frame_rate_hz": pl.Float64,
        "windows_valid": pl.UInt32,
        "windows": pl.UInt32,
        "windows_slip": pl.UInt32,
    }
    rows = [
        {
            "trial": i.trial_id,
            "file": i.file,
            "sha256": i.sha256,
            "surface": i.conditions.surface,
            "curvature": i.conditions.curvature,
            "maneuver": i.conditions.maneuver,
            "material": i.conditions.material,
            "speed_bin": i.conditions.speed_bin,
            "speed_mps": i.conditions.speed_mps,
            "direction_deg": i.conditions.direction_deg,
            "target_force_n": i.conditions.target_force_n,
            "samples": i.samples,
            "labelled": i.labelled,
            "slip_samples": i.slip_samples,
            "invalid_samples": i.invalid.get("total", 0),
            "frame_rate_hz": round(i.frame_rate_hz, 3),
            "windows_valid": sum(i.windows),
            "windows": sum(i.kept),
            "windows_slip": i.kept[1],
        }
        for i in members
    ]
    return pl.DataFrame(rows, schema=schema, orient="row") if rows else pl.DataFrame(schema=schema)


FILE_NOTES = {
    Format.PARQUET: "samples/ and windows/ (one file per trial), trials/ (part-0), Hive-partitioned by "
    "split=train|val|test (see labeller.export_parquet); a window is the samples rows "
    "end_row-W+1..end_row of its trial.",
    Format.MAT: "mat/<train|val|validation>/takktile_<object>/<maneuver>/<speed>/"
    "takktile_<trial>/data.mat in the thesis layout (its val/ is our test split; our val split "
    "is in validation/).",
}
NPY_NOTES = {
    NpyLayout.SAMPLES: "npy/<split>/samples_counts.npy float32 (M, 6) zeroed counts, each sample once, "
    "window_start.npy int64 (window k is rows window_start[k] .. +W-1), labels.npy int8, slip.npy "
    "float32 (N, 3) [vx, vy, omega], slip_type.npy, trial_index.npy (into npy/trials.json), "
    "end_row.npy; uncompressed; read with labeller.windowview.open_split.",
    NpyLayout.WINDOWS: "npy/<split>/pressure_counts.npy float32 (N, W, 6) zeroed counts, labels.npy "
    "int8, slip.npy float32 (N, 3) [vx, vy, omega], slip_type.npy, trial_index.npy (into "
    "npy/trials.json), end_row.npy; uncompressed, numpy.load(..., mmap_mode='r').",
}


def file_notes(config: ExportConfig) -> dict[str, str]:
    """What each exported format's files hold, for the card."""
    return {
        str(f): NPY_NOTES[config.npy_layout] if f is Format.NPY else FILE_NOTES[f] for f in config.formats
    }


def trial_entries(indexed: list[TrialIndex]) -> list[TrialEntry]:
    """The card's view of the indexed trials."""
    return [
        TrialEntry(
            trial_id=i.trial_id,
            file=i.file,
            sha256=i.sha256,
            split=i.split,
            conditions={
                "surface": i.conditions.surface,
                "curvature": i.conditions.curvature,
                "maneuver": i.conditions.maneuver,
                "material": i.conditions.material,
                "speed": i.conditions.speed_bin,
                "speed_mps": i.conditions.speed_mps,
                "direction_deg": i.conditions.direction_deg,
                "target_force_n": i.conditions.target_force_n,
            },
            samples=i.samples,
            labelled=i.labelled,
            slip_samples=i.slip_samples,
            windows_valid=i.windows,
            windows_kept=i.kept,
            frame_rate_hz=i.frame_rate_hz,
            invalid=i.invalid,
            contact=i.contact.to_dict(),
        )
        for i in indexed
    ]
