"""Trials and datasets in object storage: s3:// URLs through s3fs against a real S3 API on loopback.

The server is moto's standalone S3 server in its own process (tests.s3server); the commands run as
subprocesses configured only by the AWS variables a user would set (AWS_ENDPOINT_URL et al.).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import fsspec
import polars as pl
import pytest

from bench.s3server import S3Server, s3_server
from schemas.errors import RemoteError
from schemas.remote import RemoteConfig, fetch, stat
from tests.cli import assert_error_line, slipkit
from tests.labeller.conftest import dataset_files
from tests.netfault import CuttingProxy, cutting_proxy


@pytest.fixture(scope="module")
def s3(tmp_path_factory: pytest.TempPathFactory) -> Iterator[S3Server]:
    with s3_server("127.0.0.1") as server, pytest.MonkeyPatch.context() as env:
        for name, value in server.environment().items():
            env.setenv(name, value)  # this process (fsspec below) and the slipkit subprocesses
        env.setenv("SLIPKIT_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield server


@pytest.fixture(scope="module")
def bucket(s3: S3Server, good_trials: list[Path]) -> str:
    """s3://lab-trials/campaign/ with the six good trials, and one more under aborted/."""
    fs = fsspec.filesystem("s3", skip_instance_cache=True)
    fs.mkdir("lab-trials")
    fs.mkdir("datasets-bucket")
    for path in good_trials:
        fs.put_file(str(path), f"lab-trials/campaign/{path.name}")
    fs.put_file(str(good_trials[0]), "lab-trials/campaign/aborted/cut.mcap")
    return "s3://lab-trials/campaign"


def test_info_and_label_read_a_trial_in_the_bucket(bucket: str, good_trials: list[Path]) -> None:
    proc = slipkit("info", f"{bucket}/trial_2.mcap", "--json")
    assert proc.code == 0, proc
    (summary,) = json.loads(proc.out)
    local = json.loads(slipkit("info", str(good_trials[2]), "--json").out)[0]
    assert summary["metadata"] == local["metadata"] and summary["topics"] == local["topics"]
    assert summary["size_bytes"] == good_trials[2].stat().st_size
    label = slipkit("label", bucket)
    assert label.code == 0, label
    assert "left out 1 trials" in label.err and all(f"trial_{i}" in label.out for i in range(6))


def test_export_bag_reads_a_trial_in_the_bucket(bucket: str, tmp_path: Path) -> None:
    proc = slipkit("export-bag", f"{bucket}/trial_0.mcap", "-o", str(tmp_path))
    assert proc.code == 0, proc
    assert (tmp_path / "trial_0" / "metadata.yaml").is_file()


def test_export_from_and_to_the_bucket_equals_the_local_export(
    bucket: str, good_trials: list[Path], tmp_path: Path
) -> None:
    local = tmp_path / "local"
    assert slipkit("export", *map(str, good_trials), "-o", str(local)).code == 0
    proc = slipkit("export", bucket, "-o", "s3://datasets-bucket/slip/v1")
    assert proc.code == 0, proc
    assert "dataset s3://datasets-bucket/slip/v1" in proc.out
    fs = fsspec.filesystem("s3", skip_instance_cache=True)
    fs.get("datasets-bucket/slip/v1/", str(tmp_path / "remote"), recursive=True)
    assert dataset_files(tmp_path / "remote") == dataset_files(local)  # byte-identical, card included
    assert_error_line(slipkit("export", bucket, "-o", "s3://datasets-bucket/slip/v1"), "already holds files")
    assert_error_line(
        slipkit("export", bucket, "-o", "s3://no-bucket-here/v1"), "bucket 'no-bucket-here' does not exist"
    )


def test_a_cached_copy_is_reused_until_the_object_changes(s3: S3Server, bucket: str, tmp_path: Path) -> None:
    config = RemoteConfig(cache_dir=tmp_path / "cache")
    url = f"{bucket}/trial_3.mcap"
    first = fetch(url, config)
    stamp = first.stat().st_mtime_ns
    assert fetch(url, config) == first and first.stat().st_mtime_ns == stamp  # not downloaded again
    fs = fsspec.filesystem("s3", skip_instance_cache=True)
    fs.pipe_file("lab-trials/scratch/t.mcap", b"x" * 10)
    copy = fetch("s3://lab-trials/scratch/t.mcap", config)
    assert copy.read_bytes() == b"x" * 10
    fs.pipe_file("lab-trials/scratch/t.mcap", b"y" * 10)  # same size, another ETag
    assert stat("s3://lab-trials/scratch/t.mcap", config).version != ""
    assert fetch("s3://lab-trials/scratch/t.mcap", config).read_bytes() == b"y" * 10


def test_catalogue_of_the_bucket_and_export_by_query(
    bucket: str, good_trials: list[Path], tmp_path: Path
) -> None:
    catalog = tmp_path / "catalog.parquet"
    proc = slipkit("catalog", bucket, "-o", str(catalog))
    assert proc.code == 0, proc
    rows = pl.read_parquet(catalog)
    assert sorted(rows["url"]) == [f"{bucket}/{p.name}" for p in good_trials]
    again = slipkit("catalog", bucket, "-o", str(catalog))
    assert "read 0, unchanged 6" in again.out, again
    out = tmp_path / "sphere"
    assert (
        slipkit("export", "--catalog", str(catalog), "--where", "surface = 'sphere'", "-o", str(out)).code
        == 0
    )
    card = json.loads((out / "card.json").read_text())
    assert sorted(t["trial_id"] for t in card["trials"]) == ["trial_1", "trial_4"]
    fs = fsspec.filesystem("s3", skip_instance_cache=True)
    fs.put_file(str(good_trials[0]), "lab-trials/campaign/trial_1.mcap")  # replaced since
    assert_error_line(
        slipkit(
            "export", "--catalog", str(catalog), "--where", "surface = 'sphere'", "-o", str(tmp_path / "x")
        ),
        f"{bucket}/trial_1.mcap",
    )
    assert not (tmp_path / "x").exists()
    fs.put_file(str(good_trials[1]), "lab-trials/campaign/trial_1.mcap")  # put back for the other tests


def test_store_errors_are_one_line(s3: S3Server, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = str(tmp_path / "ds")
    assert_error_line(
        slipkit("export", "s3://no-such-bucket/trials", "-o", out), "s3://no-such-bucket/trials"
    )
    assert_error_line(slipkit("info", "s3://lab-trials/campaign/missing.mcap"), "not found")
    with pytest.raises(RemoteError, match="not found"):
        stat("s3://lab-trials/campaign/missing.mcap")
    monkeypatch.setenv("AWS_ENDPOINT_URL", "http://127.0.0.1:9")  # nothing listens: unreachable
    assert_error_line(slipkit("label", "s3://lab-trials/campaign", timeout=120), "Could not connect")
    assert not (tmp_path / "ds").exists()


def test_an_unauthorised_client_is_refused(
    good_trials: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with s3_server("127.0.0.1", check_auth=True) as guarded:
        for name, value in guarded.environment().items():
            monkeypatch.setenv(name, value)  # keys the server does not know
        assert_error_line(
            slipkit("catalog", "s3://lab-trials/campaign", "-o", str(tmp_path / "c.parquet")), "access denied"
        )
        assert_error_line(slipkit("export", str(good_trials[0]), "-o", "s3://datasets/x"), "access denied")
    assert not (tmp_path / "c.parquet").exists()


def test_an_export_larger_than_the_cache_streams_through_it(
    bucket: str, good_trials: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With room for two and a half trials, an export of six from the bucket evicts each copy once
    its task has read it: the dataset is the local export's, and the cache ends within its limit."""
    limit = int(2.5 * max(p.stat().st_size for p in good_trials))
    cache = tmp_path / "cache"
    monkeypatch.setenv("SLIPKIT_CACHE", str(cache))
    monkeypatch.setenv("SLIPKIT_CACHE_MAX", str(limit))
    local = tmp_path / "local"
    assert slipkit("export", *map(str, good_trials), "-o", str(local)).code == 0
    proc = slipkit("-v", "export", bucket, "-o", str(tmp_path / "remote"))
    assert proc.code == 0, proc
    assert dataset_files(tmp_path / "remote") == dataset_files(local)
    assert "evicted" in proc.err, proc.err
    held = sum(f.stat().st_size for f in (cache / "remote").rglob("*") if f.is_file())
    assert held <= limit, f"the cache holds {held} bytes, its limit is {limit}"


def _through(proxy: CuttingProxy, monkeypatch: pytest.MonkeyPatch) -> None:
    """Send the slipkit subprocesses through `proxy`; two attempts per request (a user's own
    botocore setting), so a store that is gone fails in seconds."""
    monkeypatch.setenv("AWS_ENDPOINT_URL", proxy.endpoint)
    monkeypatch.setenv("AWS_RETRY_MODE", "standard")
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "2")


def _moto(s3: S3Server) -> tuple[str, int]:
    host, port = s3.endpoint.removeprefix("http://").rsplit(":", 1)
    return host, int(port)


def test_an_upload_cut_once_is_retried_and_the_dataset_is_whole(
    s3: S3Server, bucket: str, good_trials: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The connection reset in the middle of the upload (a dropped link): the client's retry
    sends the object again, and the dataset in the bucket is the local export, card and all."""
    local = tmp_path / "local"
    assert slipkit("export", *map(str, good_trials), "-o", str(local)).code == 0
    size = sum(f.stat().st_size for f in local.rglob("*") if f.is_file())
    with cutting_proxy(_moto(s3), cut_after=size // 2, stay_down=False) as proxy:
        _through(proxy, monkeypatch)
        proc = slipkit("export", *map(str, good_trials), "-o", "s3://datasets-bucket/cut-once")
        assert proxy.cuts == 1, proxy
    assert proc.code == 0, proc
    fs = fsspec.filesystem("s3", skip_instance_cache=True, endpoint_url=s3.endpoint)
    fs.get("datasets-bucket/cut-once/", str(tmp_path / "remote"), recursive=True)
    assert dataset_files(tmp_path / "remote") == dataset_files(local)


def test_a_store_lost_mid_upload_leaves_no_dataset_that_looks_complete(
    s3: S3Server, bucket: str, good_trials: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The store goes away half-way through the upload: one error line that says what is left, no
    card.json in the bucket (a dataset without it is incomplete), and an export to the same place
    later is refused, naming the incomplete dataset, until it is deleted."""
    local = tmp_path / "local"
    assert slipkit("export", *map(str, good_trials), "-o", str(local)).code == 0
    size = sum(f.stat().st_size for f in local.rglob("*") if f.is_file())
    url = "s3://datasets-bucket/lost"
    with cutting_proxy(_moto(s3), cut_after=size // 2, stay_down=True) as proxy:
        _through(proxy, monkeypatch)
        proc = slipkit("export", *map(str, good_trials), "-o", url)
    line = assert_error_line(proc, "cannot upload the dataset")
    assert "could not be removed" in line and f"delete {url}" in line, line
    fs = fsspec.filesystem("s3", skip_instance_cache=True, endpoint_url=s3.endpoint)
    left = [p.rsplit("/", 1)[-1] for p in fs.find("datasets-bucket/lost")]
    assert left, "nothing was uploaded before the cut: the test cut too early"
    assert "card.json" not in left
    monkeypatch.setenv("AWS_ENDPOINT_URL", s3.endpoint)  # the store is back
    again = slipkit("export", *map(str, good_trials), "-o", url)
    assert_error_line(again, "holds an incomplete dataset (no card.json")
    fs.rm("datasets-bucket/lost", recursive=True)
    assert slipkit("export", *map(str, good_trials), "-o", url).code == 0
    assert fs.isfile("datasets-bucket/lost/card.json")
