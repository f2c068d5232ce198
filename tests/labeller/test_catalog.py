"""`slipkit catalog` and `slipkit export --catalog --where`: rows, incremental updates, stale rows."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
from pathlib import Path

import polars as pl
import pytest

from labeller.catalog import build_catalog
from sim.synthetic_phases import write_trial
from tests.cli import assert_error_line, slipkit
from tests.labeller.conftest import dataset_files, standard_specs


@pytest.fixture
def collection(trial_dir: Path, tmp_path: Path) -> Path:
    """A writable copy of the labeller's trials (six good, three unusable) with one set aside."""
    folder = tmp_path / "trials"
    shutil.copytree(trial_dir, folder)
    (folder / "aborted").mkdir()
    shutil.copy(folder / "trial_0.mcap", folder / "aborted" / "trial_0_cut.mcap")
    return folder


def test_one_row_per_trial_with_its_metadata_and_health(collection: Path, tmp_path: Path) -> None:
    out = tmp_path / "catalog.parquet"
    proc = slipkit("catalog", str(collection), "-o", str(out))
    assert proc.code == 0, proc
    assert "9 trials" in proc.out and "read 9" in proc.out and "1 set aside" in proc.out
    rows = pl.read_parquet(out).sort("file_name")
    specs = {s.trial_id: s for s in standard_specs()}
    assert sorted(rows.filter(pl.col("healthy"))["trial_id"]) == sorted([*specs, "nosync"])
    nosync = rows.filter(pl.col("trial_id") == "nosync")  # a sound file without samples
    assert nosync["messages_sync_sample"].item() is None
    good = rows.filter(pl.col("healthy") & pl.col("messages_sync_sample").is_not_null())
    assert sorted(good["trial_id"]) == sorted(specs)  # the written specs: the truth
    for row in good.iter_rows(named=True):
        spec = specs[row["trial_id"]]
        assert row["surface"] == spec.surface and row["surface_axis"] == spec.surface_axis
        path = collection / row["file_name"]
        assert row["url"] == str(path.resolve()) and row["size_bytes"] == path.stat().st_size
        written = sum(p.samples for p in spec.phases)
        assert row["messages_sync_sample"] == written
        # stamps 10 ms apart, a gap in the spec is 5 periods long
        assert row["duration_s_sync_sample"] == pytest.approx((written - 1 + 4 * len(spec.gaps_after)) * 0.01)
        assert row["rig_frame_rate_hz"] == 100.0 and row["health"] == "finished" and row["crc"] == "ok"
    digest = hashlib.sha256((collection / "trial_3.mcap").read_bytes()).hexdigest()
    assert rows.filter(pl.col("file_name") == "trial_3.mcap")["sha256"].item() == digest
    unhealthy = dict(rows.filter(~pl.col("healthy")).select("file_name", "health").iter_rows())
    assert unhealthy["corrupt.mcap"] == "unreadable" and unhealthy["unfinished.mcap.partial"] == "partial"
    # queried as a user would, with polars' SQL
    picked = pl.SQLContext(trials=rows).execute("SELECT trial_id FROM trials WHERE surface = 'sphere'")
    assert sorted(picked.collect()["trial_id"]) == ["trial_1", "trial_4"]


def test_a_second_run_reads_only_new_and_changed_files(collection: Path, tmp_path: Path) -> None:
    first = build_catalog([collection])
    assert (first.read, first.reused, first.removed) == (9, 0, 0)
    again = build_catalog([collection], first.frame)
    assert (again.read, again.reused) == (0, 9) and again.frame.equals(first.frame)
    write_trial(collection, dataclasses.replace(standard_specs()[0], trial_id="trial_new"))
    os.utime(collection / "trial_2.mcap", ns=(1, 1))  # touched: its version changed
    (collection / "trial_5.mcap").unlink()
    third = build_catalog([collection], again.frame)
    assert (third.read, third.reused, third.removed) == (2, 7, 1)
    assert "trial_new" in third.frame["trial_id"].to_list()
    assert "trial_5" not in third.frame["trial_id"].to_list()
    # rows of a folder not catalogued this time are kept
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(collection / "trial_1.mcap", other / "elsewhere.mcap")
    merged = build_catalog([other], third.frame)
    assert merged.frame.height == third.frame.height + 1 and merged.read == 1


def test_export_from_a_catalogue_equals_the_export_of_its_files(collection: Path, tmp_path: Path) -> None:
    catalog = tmp_path / "catalog.parquet"
    assert slipkit("catalog", str(collection), "-o", str(catalog)).code == 0
    where = "healthy and messages_sync_sample > 0 and surface <> 'cylinder'"
    by_query = slipkit("export", "--catalog", str(catalog), "--where", where, "-o", str(tmp_path / "a"))
    assert by_query.code == 0, by_query
    names = [f"trial_{i}.mcap" for i in (0, 1, 3, 4)]  # planar and sphere
    by_files = slipkit("export", *(str(collection / n) for n in names), "-o", str(tmp_path / "b"))
    assert by_files.code == 0, by_files
    assert dataset_files(tmp_path / "a") == dataset_files(tmp_path / "b")


def test_a_changed_file_is_refused_not_used(collection: Path, tmp_path: Path) -> None:
    catalog = tmp_path / "catalog.parquet"
    assert slipkit("catalog", str(collection), "-o", str(catalog)).code == 0
    with (collection / "trial_1.mcap").open("ab") as f:
        f.write(b"\0")  # grown since
    assert_error_line(
        slipkit("export", "--catalog", str(catalog), "--where", "healthy", "-o", str(tmp_path / "a")),
        "changed since they were catalogued: " + str((collection / "trial_1.mcap").resolve()),
    )
    assert not (tmp_path / "a").exists()
    # same size and modification time, other bytes: only the SHA-256 can tell
    path = collection / "trial_4.mcap"
    data, st = path.read_bytes(), path.stat()
    assert slipkit("catalog", str(collection), "-o", str(catalog)).code == 0
    assert b"trial_4" in data
    path.write_bytes(bytes(data).replace(b"trial_4", b"trial_Z"))  # its metadata, uncompressed
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert_error_line(
        slipkit(
            "export", "--catalog", str(catalog), "--where", "trial_id = 'trial_4'", "-o", str(tmp_path / "b")
        ),
        "differ from their catalogued SHA-256: trial_4.mcap",
    )
    assert not (tmp_path / "b").exists()


def test_bad_catalogue_input_is_one_error_line(collection: Path, tmp_path: Path) -> None:
    catalog = tmp_path / "catalog.parquet"
    assert slipkit("catalog", str(collection), "-o", str(catalog)).code == 0
    out = str(tmp_path / "ds")
    assert_error_line(
        slipkit("export", "--catalog", str(catalog), "--where", "colour = 'red'", "-o", out), '"colour"'
    )
    assert_error_line(
        slipkit("export", "--catalog", str(catalog), "--where", "surface =", "-o", out), "not a valid"
    )
    assert_error_line(
        slipkit("export", "--catalog", str(catalog), "--where", "repeat > 99", "-o", out), "no catalogued"
    )
    assert_error_line(slipkit("export", str(collection), "--catalog", str(catalog), "-o", out), "not both")
    assert_error_line(slipkit("export", "--where", "healthy", "-o", out), "give --catalog")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet")
    assert_error_line(
        slipkit("export", "--catalog", str(tmp_path / "junk.parquet"), "-o", out), "not a readable"
    )
    assert_error_line(slipkit("catalog", str(collection), "-o", str(tmp_path / "c.csv")), ".parquet")
    empty = tmp_path / "empty"
    empty.mkdir()
    assert_error_line(slipkit("catalog", str(empty), "-o", str(tmp_path / "e.parquet")), "no trial files")
    assert not (tmp_path / "ds").exists() and not (tmp_path / "e.parquet").exists()
