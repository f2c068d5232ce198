"""The Parquet exports open in the tools people query datasets with, as written: DuckDB and Hugging
Face `datasets` (the README shows both). Counts are checked against the dataset card, values
against the trial files' own samples."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pytest

from labeller.config import ExportConfig
from labeller.pipeline import export_dataset
from schemas.topics import SYNC_SAMPLE
from schemas.trial import TrialReader


@pytest.fixture(scope="module")
def dataset(good_trials: list[Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("readers") / "ds"
    export_dataset(good_trials, out, ExportConfig())
    return out, json.loads((out / "card.json").read_text())


def test_duckdb_reads_samples_and_windows(
    dataset: tuple[Path, dict[str, Any]], good_trials: list[Path]
) -> None:
    root, card = dataset
    con = duckdb.connect()
    scan = "read_parquet('{}/{}/**/*.parquet', hive_partitioning=true)".format
    samples = dict(con.sql(f"SELECT split, count(*) FROM {scan(root, 'samples')} GROUP BY split").fetchall())
    assert samples == {s: v["samples"] for s, v in card["splits"].items() if v["samples"]}
    windows = con.sql(
        f"SELECT split, label, count(*) FROM {scan(root, 'windows')} GROUP BY split, label"
    ).fetchall()
    for split, label, count in windows:
        assert card["splits"][split]["windows"][{0: "no_slip", 1: "slip"}[label]] == count
    # a trial's pressures as DuckDB reads them are the recorded /sync/sample values
    trial = card["trials"][0]
    path = next(p for p in good_trials if p.name == trial["file"])
    with TrialReader(path) as reader:
        recorded = reader.frame(SYNC_SAMPLE)["pressure_zeroed_counts_0"].to_numpy()
    got = con.sql(
        f"SELECT pressure_zeroed_counts_0 FROM {scan(root, 'samples')} "
        f"WHERE trial = '{trial['trial_id']}' ORDER BY row"
    ).fetchnumpy()["pressure_zeroed_counts_0"]
    np.testing.assert_allclose(got, recorded[: got.size], rtol=0, atol=1e-3)


def test_hugging_face_datasets_loads_the_splits(
    dataset: tuple[Path, dict[str, Any]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))  # its cache; and never the Hub
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    from datasets import load_dataset

    root, card = dataset
    splits = [s for s, v in card["splits"].items() if v["trials"]]
    windows = load_dataset(
        "parquet",
        data_files={s: str(root / "windows" / f"split={s}" / "*.parquet") for s in splits},
        cache_dir=str(tmp_path / "hf" / "datasets"),
    )
    for split in splits:
        labels = np.asarray(windows[split]["label"])
        counts = card["splits"][split]["windows"]
        assert (labels == 0).sum() == counts["no_slip"] and (labels == 1).sum() == counts["slip"]
    assert set(windows["train"].column_names) >= {"trial", "end_row", "label"}
