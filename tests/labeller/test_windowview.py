"""The window view: the samples layout gives exactly the materialised windows, pickles, fails clearly."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from labeller.config import SPLITS, Balance, ExportConfig, Format, NpyLayout, WindowConfig
from labeller.errors import DatasetFileError, DatasetSplitError, LabelConfigError, LabellerError
from labeller.pipeline import export_dataset
from labeller.windowview import WindowView, open_split

W = 100
PER_WINDOW = ("labels", "slip", "slip_type", "trial_index", "end_row")


@pytest.fixture(scope="module")
def both(good_trials: list[Path], tmp_path_factory: pytest.TempPathFactory) -> dict[NpyLayout, Path]:
    """The same trials exported in both layouts (npy and parquet, kPa too)."""
    root = tmp_path_factory.mktemp("layouts")
    formats = (Format.PARQUET, Format.NPY)
    return {
        layout: export_dataset(
            good_trials, root / str(layout), ExportConfig(formats=formats, npy_kpa=True, npy_layout=layout)
        ).root
        for layout in NpyLayout
    }


def test_the_samples_layout_gives_every_materialised_window_bit_for_bit(both: dict[NpyLayout, Path]) -> None:
    checked = 0
    for split in SPLITS:
        folder = both[NpyLayout.WINDOWS] / "npy" / split
        for pressure in ("counts", "kpa"):
            # The old layout's own file, read without the view, is the reference.
            reference = np.load(folder / f"pressure_{pressure}.npy")
            view = open_split(both[NpyLayout.SAMPLES], split, pressure=pressure)  # type: ignore[arg-type]
            assert view.window == W and len(view) == len(reference)
            batch = view.windows(slice(None))
            assert batch.dtype == np.float32 and batch.shape == reference.shape
            assert batch.tobytes() == reference.tobytes()
            for i in range(len(view)):
                window, label = view[i]
                assert window.tobytes() == reference[i].tobytes()
                assert label == int(view.labels[i])
            checked += len(view)
        for name in PER_WINDOW:
            np.testing.assert_array_equal(
                getattr(open_split(both[NpyLayout.SAMPLES], split), name), np.load(folder / f"{name}.npy")
            )
    assert checked > 1000


def test_short_windows_unbalanced_match_too(good_trials: list[Path], tmp_path: Path) -> None:
    # Every valid window kept (the samples are then almost all covered) and one-sample windows.
    for length in (1, 7):
        config = {"formats": (Format.NPY,), "balance": Balance.NONE, "window": WindowConfig(length=length)}
        roots = [
            export_dataset(
                good_trials, tmp_path / f"{layout}{length}", ExportConfig(npy_layout=layout, **config)
            ).root
            for layout in NpyLayout
        ]
        for split in SPLITS:
            new, old = (open_split(root, split) for root in roots)
            assert new.window == old.window == length and len(new) == len(old)
            assert new.windows(slice(None)).tobytes() == old.windows(slice(None)).tobytes()


def test_a_window_is_the_trials_own_samples_without_a_copy(both: dict[NpyLayout, Path]) -> None:
    root = both[NpyLayout.SAMPLES]
    samples = pl.read_parquet(root / "samples", hive_partitioning=True, hive_schema={"split": pl.String})
    columns = [f"pressure_zeroed_counts_{i}" for i in range(6)]
    view = open_split(root, "train")
    assert view.trial_ids == json.loads((root / "npy" / "trials.json").read_text())
    for k in np.linspace(0, len(view) - 1, 7).astype(int):
        window, label = view[int(k)]
        assert not window.flags.owndata and not window.flags.writeable  # a view of the mapped file
        trial = view.trial_ids[int(view.trial_index[k])]
        end = int(view.end_row[k])
        rows = samples.filter(pl.col("trial") == trial).sort("row")[end - W + 1 : end + 1]
        np.testing.assert_array_equal(window, rows.select(columns).to_numpy().astype(np.float32))
        assert label == int(rows["slip"][-1])
    # Each sample is stored once: far fewer bytes than the materialised tensors.
    stored = np.load(root / "npy" / "train" / "samples_counts.npy", mmap_mode="r")
    assert stored.shape[0] < len(view) * 2
    pick = np.array([len(view) - 1, 0, 3])
    np.testing.assert_array_equal(view.windows(pick), np.stack([view[int(i)][0] for i in pick]))
    assert view.windows(2).shape == (1, W, 6)
    assert view[-1][0].tobytes() == view[len(view) - 1][0].tobytes()
    with pytest.raises(IndexError):
        view[len(view)]


def test_the_view_reads_the_materialised_layout_too(both: dict[NpyLayout, Path]) -> None:
    old = open_split(both[NpyLayout.WINDOWS], "train")
    new = open_split(both[NpyLayout.SAMPLES], "train")
    assert len(old) == len(new) and old.window == new.window == W
    assert old.windows(slice(3, 9)).tobytes() == new.windows(slice(3, 9)).tobytes()
    assert old[5][0].tobytes() == new[5][0].tobytes()
    # A dataset from before issue 16 has no layout.json: the tensor's shape gives the window.
    legacy = both[NpyLayout.WINDOWS].parent / "legacy"
    shutil.copytree(both[NpyLayout.WINDOWS] / "npy", legacy / "npy")
    (legacy / "npy" / "layout.json").unlink()
    assert open_split(legacy, "train").windows(slice(None)).tobytes() == old.windows(slice(None)).tobytes()


def test_it_pickles_as_paths_for_worker_processes(both: dict[NpyLayout, Path]) -> None:
    for root in both.values():
        view = open_split(root, "train")
        blob = pickle.dumps(view)
        assert len(blob) < 1000  # the paths, not the windows
        again = pickle.loads(blob)
        assert isinstance(again, WindowView) and len(again) == len(view)
        assert again.windows(slice(None)).tobytes() == view.windows(slice(None)).tobytes()
        np.testing.assert_array_equal(again.labels, view.labels)


def _copy(root: Path, tmp_path: Path) -> Path:
    target = tmp_path / "copy"
    shutil.copytree(root / "npy", target / "npy")
    return target


def test_a_missing_split_or_export_is_a_clear_error(both: dict[NpyLayout, Path], tmp_path: Path) -> None:
    with pytest.raises(
        DatasetSplitError, match=r"no 'holdout' split \(its npy splits are test, train, val\)"
    ):
        open_split(both[NpyLayout.SAMPLES], "holdout")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetSplitError, match="it has no npy export"):
        open_split(tmp_path / "empty", "test")
    assert issubclass(DatasetSplitError, LabellerError)
    with pytest.raises(LabelConfigError, match="pressure must be 'counts' or 'kpa'"):
        open_split(both[NpyLayout.SAMPLES], "train", pressure="pa")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda f: (f / "labels.npy").unlink(), "labels.npy is missing"),
        (lambda f: (f / "samples_counts.npy").write_bytes(b"\x93NUMPY garbage"), "not a readable .npy"),
        (lambda f: np.save(f / "labels.npy", np.zeros(3, np.int8)), "disagree on the number of windows"),
        (lambda f: np.save(f / "slip_type.npy", np.zeros(3, np.float64)), r"float64 \(3,\), not int8"),
        (
            lambda f: np.save(f / "window_start.npy", np.load(f / "window_start.npy") + 10**6),
            "points outside",
        ),
        (lambda f: (f.parent / "layout.json").write_text("{"), "not a layout description"),
        (lambda f: (f.parent / "trials.json").write_text("[]"), "points past the trials"),
    ],
)
def test_malformed_files_are_clear_errors(
    both: dict[NpyLayout, Path], tmp_path: Path, damage: object, message: str
) -> None:
    root = _copy(both[NpyLayout.SAMPLES], tmp_path)
    damage(root / "npy" / "train")  # type: ignore[operator]
    with pytest.raises(DatasetFileError, match=message):
        open_split(root, "train")


def test_kpa_without_the_kpa_export_says_how_to_get_it(good_trials: list[Path], tmp_path: Path) -> None:
    root = export_dataset(good_trials[:3], tmp_path / "ds", ExportConfig(formats=(Format.NPY,))).root
    with pytest.raises(DatasetFileError, match="--npy-kpa"):
        open_split(root, "train", pressure="kpa")
    assert not (root / "npy" / "train" / "pressure_counts.npy").exists()
    assert json.loads((root / "card.json").read_text())["config"]["npy_layout"] == "samples"
