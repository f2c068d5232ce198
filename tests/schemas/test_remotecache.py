"""The download cache's size limit: least recently used entries go first, entries in use never
(a copy being read holds a lock; a copy this process handed out is kept while it runs).

The store is fsspec's in-memory filesystem (a real fsspec store in this process); the loopback S3
server's tests (tests/labeller/test_remote.py) cover the network path."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import fsspec
import pytest

from schemas import remotecache
from schemas.errors import RemoteError
from schemas.remote import RemoteConfig, cached, fetch

SIZE = 1000


@pytest.fixture
def store() -> Iterator[str]:
    """Eight 1000-byte objects at memory://cache-test/…, each its own content."""
    fs = fsspec.filesystem("memory")
    for k in range(8):
        fs.pipe_file(f"/cache-test/t{k}.mcap", bytes([k]) * SIZE)
    remotecache._usage.clear()
    yield "memory://cache-test"
    fs.rm("/cache-test", recursive=True)
    remotecache._handed_out.clear()
    remotecache._usage.clear()


def config(tmp_path: Path, objects: float) -> RemoteConfig:
    """A cache with room for `objects` trials, no grace for entries other processes fetched."""
    return RemoteConfig(
        cache_dir=tmp_path / "cache", cache_max_bytes=int(objects * SIZE), cache_min_idle_s=0.0
    )


def cached_names(cfg: RemoteConfig) -> set[str]:
    return {
        f.name
        for e in remotecache.list_entries(cfg.cache_dir)
        for f in e.path.iterdir()
        if f.suffix == ".mcap"
    }


def read(url: str, cfg: RemoteConfig) -> bytes:
    with cached(url, cfg) as path:
        return path.read_bytes()


def test_the_least_recently_used_copies_go_first(store: str, tmp_path: Path) -> None:
    cfg = config(tmp_path, 3.9)  # three copies and their stamps fit, four do not
    for k in range(3):
        assert read(f"{store}/t{k}.mcap", cfg) == bytes([k]) * SIZE
    os.utime(_stamp(cfg, "t0.mcap"), (1, 1))
    os.utime(_stamp(cfg, "t1.mcap"), (2, 2))
    os.utime(_stamp(cfg, "t2.mcap"), (3, 3))
    assert read(f"{store}/t0.mcap", cfg) == bytes([0]) * SIZE  # a hit: t0 is now the newest
    assert read(f"{store}/t3.mcap", cfg) == bytes([3]) * SIZE  # t1, the oldest, makes room
    assert cached_names(cfg) == {"t0.mcap", "t2.mcap", "t3.mcap"}
    usage = sum(e.size for e in remotecache.list_entries(cfg.cache_dir))
    assert usage <= cfg.cache_max_bytes, usage
    assert read(f"{store}/t1.mcap", cfg) == bytes([1]) * SIZE  # evicted copies download again


def test_a_copy_being_read_is_never_evicted(store: str, tmp_path: Path) -> None:
    cfg = config(tmp_path, 2.5)
    with cached(f"{store}/t0.mcap", cfg) as held:
        for k in range(1, 6):
            read(f"{store}/t{k}.mcap", cfg)
        assert held.read_bytes() == bytes([0]) * SIZE
        assert "t0.mcap" in cached_names(cfg)
    for k in range(6, 8):
        read(f"{store}/t{k}.mcap", cfg)
    assert "t0.mcap" not in cached_names(cfg)  # once released it is old: evicted
    assert len(cached_names(cfg)) <= 2


def test_a_copy_held_by_another_process_is_never_evicted(store: str, tmp_path: Path) -> None:
    cfg = config(tmp_path, 2.5)
    read(f"{store}/t0.mcap", cfg)
    (entry,) = remotecache.list_entries(cfg.cache_dir)
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD.format(entry=str(entry.path))],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        for k in range(1, 6):
            read(f"{store}/t{k}.mcap", cfg)
        assert "t0.mcap" in cached_names(cfg)
    finally:
        holder.communicate("", timeout=10)
    read(f"{store}/t6.mcap", cfg)
    read(f"{store}/t7.mcap", cfg)
    assert "t0.mcap" not in cached_names(cfg)


def test_copies_handed_out_to_this_process_stay_and_the_limit_may_pass(
    store: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """`fetch` hands a command its trials for as long as it runs: none is evicted under it; the
    cache passes its limit (logged) rather than delete a copy the command is about to open."""
    cfg = config(tmp_path, 2.5)
    paths = [fetch(f"{store}/t{k}.mcap", cfg) for k in range(4)]
    assert [p.read_bytes() for p in paths] == [bytes([k]) * SIZE for k in range(4)]
    assert "over its limit" in caplog.text


def test_a_copy_another_process_was_handed_has_a_grace_period(store: str, tmp_path: Path) -> None:
    """A copy `fetch` handed out holds no lock; other processes leave it alone for a while (the
    moment between that process's download and its open), then it is evictable as any other."""
    cfg = RemoteConfig(cache_dir=tmp_path / "cache", cache_max_bytes=int(2.5 * SIZE), cache_min_idle_s=3600.0)
    for k in range(2):
        fetch(f"{store}/t{k}.mcap", cfg)
    remotecache._handed_out.clear()  # as seen from another process
    for k in range(2, 4):
        read(f"{store}/t{k}.mcap", cfg)
    assert {"t0.mcap", "t1.mcap"} <= cached_names(cfg)  # handed out within the hour: kept
    os.utime(_entry(cfg, "t0.mcap") / remotecache.HANDED_OUT, (1, 1))  # handed out decades ago
    read(f"{store}/t4.mcap", cfg)
    assert "t0.mcap" not in cached_names(cfg) and "t1.mcap" in cached_names(cfg)


def test_a_download_under_way_counts_whole(store: str, tmp_path: Path) -> None:
    """An export's threads download side by side: room made for one download counts its bytes
    before they arrive, so the next thread's room-making evicts for both (the limit held, where
    counting the growing file as it stood let the cache pass its limit by a trial)."""
    cfg = config(tmp_path, 2.5)
    for k in range(2):
        read(f"{store}/t{k}.mcap", cfg)
    first, second = cfg.cache_dir / "coming-1", cfg.cache_dir / "coming-2"
    try:
        first.mkdir()  # as the entry's lock makes it, before any byte arrives
        remotecache.make_room(cfg.cache_dir, SIZE, cfg.cache_max_bytes, first, 0.0)
        assert cached_names(cfg) == {"t1.mcap"}  # t0 made room for the first
        remotecache._usage.clear()  # another thread's scan, not this process's running count
        second.mkdir()
        remotecache.make_room(cfg.cache_dir, SIZE, cfg.cache_max_bytes, second, 0.0)
        assert cached_names(cfg) == set()  # the first's 1000 bytes counted although not there yet
        assert first.is_dir() and second.is_dir()  # downloads under way are never evicted
    finally:
        remotecache.arrived(first)
        remotecache.arrived(second)


@pytest.mark.parametrize(
    ("text", "size"),
    [
        ("20G", 20 * 2**30),
        ("500M", 500 * 2**20),
        ("1.5 GiB", int(1.5 * 2**30)),
        ("4096", 4096),
        ("2tb", 2 * 2**40),
    ],
)
def test_the_limit_reads_sizes(text: str, size: int) -> None:
    assert remotecache.parse_size(text) == size


def test_the_limit_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SLIPKIT_CACHE_MAX", raising=False)
    assert RemoteConfig().cache_max_bytes == remotecache.DEFAULT_MAX_BYTES
    monkeypatch.setenv("SLIPKIT_CACHE_MAX", "3G")
    assert RemoteConfig().cache_max_bytes == 3 * 2**30
    monkeypatch.setenv("SLIPKIT_CACHE_MAX", "lots")
    with pytest.raises(RemoteError, match=r"^SLIPKIT_CACHE_MAX: 'lots' is not a size such as 20G"):
        RemoteConfig()
    monkeypatch.setenv("SLIPKIT_CACHE_MAX", "0")
    with pytest.raises(RemoteError, match=r"at least one byte"):
        RemoteConfig()


def _entry_of(cfg: RemoteConfig, name: str) -> list[Path]:
    return [e.path for e in remotecache.list_entries(cfg.cache_dir) if (e.path / name).exists()]


def _entry(cfg: RemoteConfig, name: str) -> Path:
    (entry,) = _entry_of(cfg, name)
    return entry


def _stamp(cfg: RemoteConfig, name: str) -> Path:
    return _entry(cfg, name) / remotecache.STAMP


_HOLD = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from schemas.remotecache import shared_lock
    with shared_lock(Path({entry!r})):
        print("held", flush=True)
        sys.stdin.read()
    """
)
