"""End to end: trials on disk -> dataset (parquet, npy, mat, card), its invariants, determinism."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import scipy.io

from labeller.config import SPLITS, Balance, ExportConfig, Format, Holdout, LabelConfig
from labeller.errors import DatasetExistsError, LabelConfigError, UnusableTrialError
from labeller.pipeline import ExportResult, export_dataset
from labeller.windowview import open_split
from tests.labeller.conftest import dataset_files

ALL = (Format.PARQUET, Format.NPY, Format.MAT)
W = 100


def _export(inputs: list[Path], out: Path, **kwargs: object) -> ExportResult:
    return export_dataset(inputs, out, ExportConfig(formats=ALL, **kwargs))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def dataset(trial_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> ExportResult:
    return _export([trial_dir], tmp_path_factory.mktemp("export") / "ds")


def _scan(root: Path, table: str) -> pl.DataFrame:
    return pl.read_parquet(root / table, hive_partitioning=True, hive_schema={"split": pl.String}).sort(
        "trial"
    )


def test_unusable_trials_are_listed_and_skipped(dataset: ExportResult) -> None:
    skipped = {s["file"]: s["reason"] for s in dataset.card["skipped"]}
    assert sorted(skipped) == ["corrupt.mcap", "nosync.mcap", "unfinished.mcap.partial"]
    assert "slipkit recover" in skipped["unfinished.mcap.partial"]
    assert [t["trial_id"] for t in dataset.card["trials"]] == [f"trial_{i}" for i in range(6)]
    assert "unfinished" not in json.dumps(dataset.card["trials"])


def test_no_trial_is_in_two_splits(dataset: ExportResult) -> None:
    root = dataset.root
    homes: dict[str, set[str]] = {}
    for path in (root / "samples").glob("split=*/*.parquet"):
        homes.setdefault(path.stem, set()).add(path.parent.name)
    assert sorted(homes) == [f"trial_{i}" for i in range(6)]
    assert all(len(h) == 1 for h in homes.values())
    windows = _scan(root, "windows")
    per_trial = windows.group_by("trial").agg(pl.col("split").n_unique())
    assert per_trial["split"].max() == 1
    trials = _scan(root, "trials")
    assert trials.height == 6 and trials["trial"].n_unique() == 6
    assert all(f"split={s}" in str(homes[t]) for t, s in zip(trials["trial"], trials["split"], strict=True))


def test_every_split_is_exactly_balanced(dataset: ExportResult) -> None:
    windows = _scan(dataset.root, "windows")
    for split in SPLITS:
        counts = windows.filter(pl.col("split") == split)["label"].value_counts()
        assert counts.height in (0, 2)
        if counts.height:
            assert counts["count"].n_unique() == 1
        stats = dataset.card["splits"][split]["windows"]
        assert stats["slip"] == stats["no_slip"]


def test_windows_end_on_labelled_samples_and_stay_in_one_segment(dataset: ExportResult) -> None:
    samples = _scan(dataset.root, "samples")
    windows = _scan(dataset.root, "windows")
    ends = windows.join(samples, left_on=["trial", "end_row"], right_on=["trial", "row"])
    assert ends.height == windows.height
    assert ends["labelled"].all()
    assert (ends["slip"].cast(pl.Int8) == ends["label"]).all()
    starts = windows.with_columns((pl.col("end_row") - (W - 1)).alias("start_row")).join(
        samples, left_on=["trial", "start_row"], right_on=["trial", "row"], how="left"
    )
    assert starts["segment"].null_count() == 0
    assert (starts.sort("trial", "end_row")["segment"] == ends.sort("trial", "end_row")["segment"]).all()
    assert samples.filter(pl.col("trial") == "trial_1")["segment"].max() == 1  # its gap


def test_npy_windows_match_the_samples(dataset: ExportResult) -> None:
    root = dataset.root
    trial_ids = json.loads((root / "npy" / "trials.json").read_text())
    samples = _scan(root, "samples")
    counts = [f"pressure_zeroed_counts_{i}" for i in range(6)]
    for split in SPLITS:
        folder = root / "npy" / split
        stored = np.load(folder / "samples_counts.npy", mmap_mode="r")
        starts = np.load(folder / "window_start.npy")
        labels = np.load(folder / "labels.npy")
        n = dataset.card["splits"][split]["windows"]
        assert starts.shape == (n["slip"] + n["no_slip"],) and stored.dtype == np.float32
        assert stored.shape[1:] == (6,)
        assert labels.dtype == np.int8 and labels.sum() == n["slip"]
        assert np.load(folder / "slip.npy").shape == (len(labels), 3)
        trial_index, end_row = np.load(folder / "trial_index.npy"), np.load(folder / "end_row.npy")
        view = open_split(root, split)
        for k in np.linspace(0, len(labels) - 1, 5).astype(int) if len(labels) else []:
            rows = samples.filter(pl.col("trial") == trial_ids[trial_index[k]]).sort("row")
            expected = rows[int(end_row[k]) - W + 1 : int(end_row[k]) + 1].select(counts).to_numpy()
            window = stored[int(starts[k]) : int(starts[k]) + W]
            np.testing.assert_array_equal(window, expected.astype(np.float32))
            np.testing.assert_array_equal(view[int(k)][0], window)
            assert labels[k] == int(rows["slip"][int(end_row[k])]) == view[int(k)][1]


def test_mat_files_load_in_the_thesis_layout(dataset: ExportResult) -> None:
    root = dataset.root
    mats = sorted((root / "mat").rglob("data.mat"))
    assert mats
    per_dir: dict[str, int] = {}
    for path in mats:
        parts = path.relative_to(root / "mat").parts
        assert len(parts) == 6 and parts[1].startswith("takktile_") and parts[4].startswith("takktile_")
        assert path.read_bytes().startswith(b"MATLAB 5.0 MAT-file, written by slipkit")
        data = scipy.io.loadmat(path)
        n = int(data["num"][0, 0])
        assert data["pressure"].shape == (n, W, 6) and data["pressure"].dtype == np.float32
        assert data["slip"].shape == (n, 3) and data["temp"].shape == (n, 6)
        assert data["time"].shape == (n, 1) and np.all(np.diff(data["time"][:, 0]) > 0)
        assert str(data["mode"][0]) == "servo" and str(data["material"][0]) == "plastic"
        per_dir[parts[0]] = per_dir.get(parts[0], 0) + n
    splits = dataset.card["splits"]
    # the thesis's val/ is the test split; our val split lives in validation/
    for folder, split in (("train", "train"), ("val", "test"), ("validation", "val")):
        assert per_dir.get(folder, 0) == sum(splits[split]["windows"].values())
    objects = {p.relative_to(root / "mat").parts[1] for p in mats}
    assert objects <= {"takktile_plastic", "takktile_sphere", "takktile_horizontal"}


def test_card_records_hashes_thresholds_and_the_table(dataset: ExportResult, trial_dir: Path) -> None:
    card = json.loads((dataset.root / "card.json").read_text())
    assert card == dataset.card
    for trial in card["trials"]:
        assert trial["sha256"] == hashlib.sha256((trial_dir / trial["file"]).read_bytes()).hexdigest()
    assert card["config"]["label"] == {
        "slip_speed_mps": 0.003,
        "slip_omega_radps": 0.2,
        "invalid_speed_mps": 0.3,
        "contact_force_n": 0.5,
        "barometer_noise_counts": 3.0,
        "contact_disagreement_s": 0.5,
    }
    assert card["config"]["seed"] == 0 and card["slipkit_version"]
    table = card["table_4_1"]["all"]
    assert {r["slip_type"] for r in table} <= {"none", "translation", "rotation", "both"}
    total = sum(sum(s["windows"].values()) for s in card["splits"].values())
    assert sum(r["total"] for r in table) == total
    readme = (dataset.root / "README.md").read_text()
    assert "0.003 m/s" in readme and "Table 4.1" in readme and "corrupt.mcap" in readme


def test_same_inputs_give_identical_bytes(dataset: ExportResult, trial_dir: Path, tmp_path: Path) -> None:
    files = sorted(trial_dir.iterdir(), reverse=True)  # another input order, files not a folder
    again = _export(files, tmp_path / "again")
    assert dataset_files(again.root) == dataset_files(dataset.root)


def test_seed_and_thresholds_change_the_dataset(
    trial_dir: Path, tmp_path: Path, dataset: ExportResult
) -> None:
    other = _export([trial_dir], tmp_path / "seed1", seed=1)
    assert not _scan(other.root, "windows").equals(_scan(dataset.root, "windows"))
    strict_speed = export_dataset(
        [trial_dir],
        tmp_path / "fast",
        ExportConfig(label=LabelConfig(slip_speed_mps=0.06), formats=(Format.PARQUET,)),
    )
    assert strict_speed.card["config"]["label"]["slip_speed_mps"] == 0.06
    assert all(r["slip_type"] != "translation" for r in strict_speed.card["table_4_1"]["all"])


def test_balance_none_keeps_every_valid_window(trial_dir: Path, tmp_path: Path) -> None:
    result = export_dataset(
        [trial_dir], tmp_path / "all", ExportConfig(balance=Balance.NONE, formats=(Format.NPY,))
    )
    for stats in result.card["splits"].values():
        assert stats["windows"] == stats["windows_before_balance"]
    assert not (tmp_path / "all" / "samples").exists()


def test_holdout_condition_is_only_in_test(trial_dir: Path, tmp_path: Path) -> None:
    result = export_dataset(
        [trial_dir],
        tmp_path / "held",
        ExportConfig(holdout=(Holdout.parse("surface=sphere"),), formats=(Format.PARQUET,)),
    )
    by_split = {t["trial_id"]: (t["split"], t["conditions"]["surface"]) for t in result.card["trials"]}
    assert {t for t, (s, _) in by_split.items() if s == "test"} == {
        t for t, (_, surface) in by_split.items() if surface == "sphere"
    }
    with pytest.raises(LabelConfigError, match="matches none"):
        export_dataset(
            [trial_dir], tmp_path / "none", ExportConfig(holdout=(Holdout.parse("material=foam"),))
        )


def test_strict_fails_and_writes_nothing(trial_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "strict"
    with pytest.raises(UnusableTrialError, match=r"3 of 9 trials are unusable.*corrupt\.mcap"):
        export_dataset([trial_dir], out, ExportConfig(strict=True))
    assert list(tmp_path.iterdir()) == []


def test_refuses_a_non_empty_output(good_trials: list[Path], tmp_path: Path) -> None:
    (tmp_path / "keep.txt").write_text("mine")
    with pytest.raises(DatasetExistsError, match="not an empty directory"):
        export_dataset(good_trials, tmp_path)
    assert (tmp_path / "keep.txt").read_text() == "mine"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert export_dataset(good_trials[:2], empty, ExportConfig(formats=(Format.PARQUET,))).root == empty


def test_no_usable_trial_is_an_error(trial_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(UnusableTrialError, match="none of the 2 trials is usable"):
        export_dataset([trial_dir / "corrupt.mcap", trial_dir / "nosync.mcap"], tmp_path / "x")


def test_single_formats_and_kpa_tensors(good_trials: list[Path], tmp_path: Path) -> None:
    mat_only = export_dataset(good_trials, tmp_path / "mat", ExportConfig(formats=(Format.MAT,)))
    assert sorted(p.name for p in mat_only.root.iterdir()) == ["README.md", "card.json", "mat"]
    npy = export_dataset(good_trials, tmp_path / "npy", ExportConfig(formats=(Format.NPY,), npy_kpa=True))
    folder = npy.root / "npy" / "train"
    counts = np.load(folder / "samples_counts.npy", mmap_mode="r")
    kpa = np.load(folder / "samples_kpa.npy", mmap_mode="r")
    assert kpa.shape == counts.shape
    np.testing.assert_allclose(kpa[:50], counts[:50] * 0.005, rtol=1e-6)  # the writer's kPa per count
    windows = open_split(npy.root, "train", pressure="kpa").windows(slice(0, 50))
    np.testing.assert_allclose(
        windows, open_split(npy.root, "train").windows(slice(0, 50)) * 0.005, rtol=1e-6
    )
